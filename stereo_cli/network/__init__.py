"""The network's engines: a stereo-disp ONNX graph loaded once (session), run by onnxruntime
or OpenVINO (runtimes, with OpenVINO's compiled graphs kept on disk: openvino_cache), sized
to the memory it may use (memory), and the ONNX versions a graph is stamped with
(graph_versions)."""
