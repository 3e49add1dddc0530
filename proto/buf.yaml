# buf's checks for the gRPC contract (make contracts): lint on the STANDARD rules, and no
# breaking change against the committed v1 baseline (proto/baseline/olsf-v1.binpb).
version: v2
lint:
  use:
    - STANDARD
  except:
    # GetWarehouse has answered WarehouseSummary since v1; renaming it would break every client.
    - RPC_RESPONSE_STANDARD_NAME
breaking:
  use:
    - FILE
