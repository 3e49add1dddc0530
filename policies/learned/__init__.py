"""The learned policy heads at run time: the model store, onnxruntime sessions, decoding,
and the ``bq`` policy that runs the order, tote and robot heads in sequence. No torch here."""
