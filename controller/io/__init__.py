"""Writers: run data as CSV (``csv_out``), and what the command lines print (``cli_out``)."""
