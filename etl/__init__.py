"""ETL: nuPlan logs and maps in, scenario windows out, and the synthetic generator of both.

    etl.nuplan     nuPlan I/O: log databases and GeoPackage maps, read and written (see its map)
    etl.scenarios  scenario types and windows: where windows start in a log, the log splits
    etl.synth      the synthetic generator: towns, traffic, tags, `flora synth` (see its map)
"""
