"""The bag library: MCAP writer, reader, metadata, recovery, message schemas and log times."""
