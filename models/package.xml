<?xml version="1.0"?>
<!-- Makes models/ resolvable as package://uuv_drake/... (register with
     parser.package_map().AddPackageXml("models/package.xml")). -->
<package format="2">
  <name>uuv_drake</name>
  <version>0.1.0</version>
  <description>Models (SDF, meshes) of the uuv_drake UUV + Puma 560 simulation.</description>
  <maintainer email="uuv_drake@example.com">uuv_drake</maintainer>
  <license>BSD-3-Clause</license>
</package>
