"""A headless viser client for tests and benchmarks: connect to a viser websocket (directly, or through
the app's relay at ``ws://127.0.0.1:PORT/ws/viser/<id>``) without a browser, decode every frame, and
keep a model of the scene the browser would show. One job per module; import each name from its own:

``client``
    ``ViserProbe.connect(url, *, subprotocol=None, origin=None, extra_headers=None, initial_camera=...)``:
    async context manager yielding a connected :class:`ViserProbe` (``probe.messages``, ``probe.nodes``,
    ``probe.gui``, ``probe.camera``, ``probe.raw_bytes``, ``await probe.wait_for(...)``,
    ``await probe.send_camera(...)``, ``probe.find_strings(...)``, ``probe.find_points_near(...)``);
    ``open_probe(url, **kw)``: the same from synchronous code (a :class:`SyncViserProbe` whose event loop
    runs in a daemon thread); ``probe_scene(url, *, until=None, timeout_s=5.0, **kw) -> ProbeState``:
    connect, wait for ``until`` (default: the end of the initial replay), disconnect, return the state.
``scene``
    ``ProbeState`` (every message and frame received, and their searches) and ``SceneState`` (the scene
    and GUI a browser would hold after them).
``camera``
    ``CameraSpec``, ``DEFAULT_CAMERA``, ``camera_message(...)`` (the ``ViewerCameraMessage`` a browser
    sends) and ``CAMERA_TYPES`` (the server's commands that move a client's view).
``wire``
    ``decode_frame(frame) -> DecodedFrame`` / ``encode_client_message(dict) -> bytes``: the codec on its
    own, and viser 1.1.1's wire protocol as verified against a real ``viser.ViserServer`` (its docstring).
"""
