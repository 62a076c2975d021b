"""nuPlan I/O: log databases and GeoPackage maps in nuplan-devkit's formats, read and written.

    etl.nuplan.schema      the log tables and map layers, one definition for readers and writers
    etl.nuplan.log         one log in memory: LogMeta, NuPlanLog, WindowReadiness, summarize
    etl.nuplan.db          the reader of log databases (SQLite → NuPlanLog)
    etl.nuplan.db_writer   the atomic writer of log databases
    etl.nuplan.maps        the map in memory (VectorLayer, Region, Route, NuPlanMap), load_map
    etl.nuplan.gpkg        reading GeoPackage layers: typed columns, geometry, CRS
    etl.nuplan.map_arrays  array helpers of the map: fid lookups, adjacency lists, geometry
    etl.nuplan.map_writer  the atomic writer of GeoPackage maps and the maps version file
"""
