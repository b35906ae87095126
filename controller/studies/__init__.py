"""Studies: many batch simulations of one base run with parameters varied, on Dask.

Pure parts (no file, cluster or clock): the study file's model (``model``), the dotted
paths (``paths``), the variants (``expand``) and the sensitivity ranking (``sensitivity``).
Around them: the variants' runs checked against the file formats (``resolve``), one
variant's row (``variant``: the code of ``ddtv simulate``), the study's directory
(``store``), the Dask runner (``runner``, ``progress``), the report (``report``) and the
commands (``cli``). docs/studies.md.
"""
