"""The sotseq REST and WebSocket service (FastAPI), a thin layer over the library.

``app`` builds the application (:func:`service.app.create_app`) and serves it
(:func:`service.app.run`, behind ``sotseq serve``); ``routers`` holds one router per resource
under ``/v1``; ``dependencies`` what routes get from their app (settings, training jobs,
compute slots, the API key check, robot and model lookups); ``inputs`` reads request
documents into library objects and estimates their memory; ``compute`` runs heavy work in the
compute slots under a deadline; ``errors``, ``responses`` and ``middleware`` hold the error
contract, strict-JSON answers, request ids, strict bodies and the body-size limit;
``schemas`` the request and response bodies; ``settings`` the deployment's settings; ``jobs``
the training-job store; ``client`` a reference client of the stream.
"""
