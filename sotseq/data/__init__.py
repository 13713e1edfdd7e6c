"""Data shipped with sotseq: candidate libraries, sequence models and skeleton maps, as JSON."""

from pathlib import Path

DATA_DIR = Path(__file__).parent
