//! Point-cloud and mesh file formats (PLY, PCD, XYZ/TXT) and atomic writes.
