import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("CRM_FAST", "1")  # notebooks and the CLI shrink their budgets under test
