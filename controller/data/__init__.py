"""Built-in data, file formats and their validation.

``profile``, ``bench`` and ``cycle`` define the three public file formats (documented in the
README); ``builtin`` resolves a built-in name or a file path to a validated object.
"""
