"""Geometry shared by the method's layers: rigid registration of part point clouds (:mod:`.registration`)."""
