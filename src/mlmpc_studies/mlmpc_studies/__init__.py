"""Studies: a study file expanded into cells (one campaign each), run as Dask tasks, every
batch a row of one Parquet store read with DuckDB; report figures; Optuna tuning.
Plain Python, no ROS import."""
