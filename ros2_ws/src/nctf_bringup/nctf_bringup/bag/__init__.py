"""Plain-Python bag core: schemas, metadata.yaml, MCAP writer, reader, extraction."""
