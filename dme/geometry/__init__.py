"""Geometry shared by the method's layers: point-cloud file formats (:mod:`.pointcloud_io`) and rigid
registration of part point clouds (:mod:`.registration`)."""
