"""The web app: FastAPI factory (`app.web.factory.create_app`), settings, auth, the viser relay, routes."""
