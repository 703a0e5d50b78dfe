"""`graspkit serve`: grasp synthesis as a warm HTTP/JSON service, and `Client`, its Python client.

`app` holds the FastAPI routes, `pool` the worker processes that search (each with a memory
cache of prepared meshes), `worker` one worker's loop, `client` the `httpx` client. The server
needs the ``serve`` extra (``pip install 'graspkit[serve]'``); the client needs only httpx.
"""
