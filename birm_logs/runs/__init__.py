"""Work that produces logs: recorded simulations and replays, fleets of tasks, Parquet datasets."""
