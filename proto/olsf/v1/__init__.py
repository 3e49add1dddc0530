"""Generated gRPC stubs of ``proto/olsf/v1/decision.proto`` (package ``olsf.v1``); do not edit.

Regenerate from the repository root (``tests/test_service_grpc.py`` checks that this gives the same files):

    python -m grpc_tools.protoc -Iproto --python_out=proto --pyi_out=proto \\
        --grpc_python_out=proto proto/olsf/v1/decision.proto
"""
