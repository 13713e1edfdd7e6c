"""The sotseq REST service (FastAPI), a thin layer over the library: not written yet."""
