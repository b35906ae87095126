"""The REST API (``/api``) and the websockets (``/ws``): one router per resource."""
