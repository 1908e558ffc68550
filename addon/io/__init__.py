"""Files: the thesis's .M model files (the .mms files are read natively, see muscle/params.py)."""
