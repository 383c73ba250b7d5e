"""Files: one module per file format (its reader, writer, format name and version), the atomic writer and the
provenance every file carries. Imports no pipeline stage."""
