"""The harness that the tests, the benchmarks and the tools share to drive the app from outside: the app on a
real port (`server`, `served`), a headless viser client (`viser_probe`), scripted participants over HTTP and
websockets (`study_flow`, `participant_clients`), Debian's Chromium and nginx (`chromium`, `key_latency`,
`nginx`) and the conformance test's stuck detector (`stuck`).

It is installed with the project (`pip install -e .`) so that benchmarks/ and tools/ import it without
touching sys.path; it needs the dev extra (httpx, zstandard, playwright), and nothing in sim/, strategies/
or app/ may import it (the served app and the container image do without it).
"""
