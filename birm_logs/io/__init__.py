"""Logs as files: the recorder, the readers (pandas, Arrow, Parquet), check and recover."""
