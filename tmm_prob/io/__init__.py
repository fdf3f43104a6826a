"""Reading and writing files safely: every malformed input is a :class:`~tmm_prob.errors.FormatError`,
every output folder appears complete or not at all (:mod:`tmm_prob.io.files`)."""

from .files import (
    MANIFEST_NAME,
    atomic_directory,
    check_output_dir,
    config_hash,
    read_json,
    read_manifest,
    read_text,
    same_output,
    seal_directory,
    write_json_atomic,
    write_text_atomic,
)

__all__ = [
    "MANIFEST_NAME",
    "atomic_directory",
    "check_output_dir",
    "config_hash",
    "read_json",
    "read_manifest",
    "read_text",
    "same_output",
    "seal_directory",
    "write_json_atomic",
    "write_text_atomic",
]
