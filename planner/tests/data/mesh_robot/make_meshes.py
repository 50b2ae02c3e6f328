#!/usr/bin/env python3
"""Writes the meshes of the mesh_robot test package (run from this folder; the output is
committed). Each mesh is a primitive of urdf/mesh_robot_primitives.urdf, tessellated:

  meshes/base.stl   binary STL, box 0.4 x 0.3 x 0.1 m, z from 0 to 0.1 (not centred)
  meshes/link1.obj  OBJ, cylinder r = 0.05 m, 32 sides, z from 0 to 0.2 (URDF scale z 2)
  meshes/link2.dae  COLLADA in mm (<unit meter="0.001">), box 300 x 60 x 60 centred,
                    placed by its node's matrix at x = +150 mm
  meshes/tool.stl   ASCII STL, cylinder r = 0.03 m, 16 sides, length 0.08 along z, centred

Polygons are inscribed in their circles: a prism with n sides is inside the cylinder and at
most r(1 - cos(pi/n)) from its surface.
"""
import math
import struct


def box(lo, hi):
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    v = [(x, y, z) for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)]
    # outward, counter-clockwise
    f = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
         (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    return v, f


def prism(r, z0, z1, n):
    v = [(r * math.cos(2 * math.pi * k / n), r * math.sin(2 * math.pi * k / n), z) for z in (z0, z1) for k in range(n)]
    v += [(0.0, 0.0, z0), (0.0, 0.0, z1)]
    b, t = 2 * n, 2 * n + 1
    f = []
    for k in range(n):
        k1 = (k + 1) % n
        f += [(k, k1, n + k1), (k, n + k1, n + k), (b, k1, k), (t, n + k, n + k1)]
    return v, f


def normal(v, f):
    a, b, c = (v[i] for i in f)
    u = [b[i] - a[i] for i in range(3)]
    w = [c[i] - a[i] for i in range(3)]
    n = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]]
    m = math.sqrt(sum(x * x for x in n))
    return [x / m for x in n]


v, f = box((-0.2, -0.15, 0.0), (0.2, 0.15, 0.1))
with open("meshes/base.stl", "wb") as out:
    out.write(b"mesh_robot base: box 0.4 x 0.3 x 0.1 m".ljust(80, b" "))
    out.write(struct.pack("<I", len(f)))
    for t in f:
        out.write(struct.pack("<3f", *normal(v, t)))
        for i in t:
            out.write(struct.pack("<3f", *v[i]))
        out.write(b"\0\0")

v, f = prism(0.05, 0.0, 0.2, 32)
with open("meshes/link1.obj", "w") as out:
    out.write("# mesh_robot link1: cylinder r = 0.05 m, 32 sides, z 0..0.2 (URDF scales z by 2)\ng link1\n")
    for p in v:
        out.write("v %.9g %.9g %.9g\n" % p)
    for t in f:
        out.write("f %d %d %d\n" % tuple(i + 1 for i in t))

v, f = box((-150.0, -30.0, -30.0), (150.0, 30.0, 30.0))
pos = " ".join("%g %g %g" % p for p in v)
idx = " ".join("%d %d %d" % t for t in f)
with open("meshes/link2.dae", "w") as out:
    out.write(f"""<?xml version="1.0" encoding="utf-8"?>
<!-- mesh_robot link2: box 300 x 60 x 60 mm, centred, moved +150 mm along x by its node -->
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="millimeter" meter="0.001"/><up_axis>Z_UP</up_axis></asset>
  <library_geometries>
    <geometry id="box" name="box">
      <mesh>
        <source id="box-pos">
          <float_array id="box-pos-array" count="{3 * len(v)}">{pos}</float_array>
          <technique_common>
            <accessor source="#box-pos-array" count="{len(v)}" stride="3">
              <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
            </accessor>
          </technique_common>
        </source>
        <vertices id="box-vtx"><input semantic="POSITION" source="#box-pos"/></vertices>
        <triangles count="{len(f)}">
          <input semantic="VERTEX" source="#box-vtx" offset="0"/>
          <p>{idx}</p>
        </triangles>
      </mesh>
    </geometry>
  </library_geometries>
  <library_visual_scenes>
    <visual_scene id="scene">
      <node id="link2" name="link2">
        <matrix>1 0 0 150 0 1 0 0 0 0 1 0 0 0 0 1</matrix>
        <instance_geometry url="#box"/>
      </node>
    </visual_scene>
  </library_visual_scenes>
  <scene><instance_visual_scene url="#scene"/></scene>
</COLLADA>
""")

v, f = prism(0.03, -0.04, 0.04, 16)
with open("meshes/tool.stl", "w") as out:
    out.write("solid tool\n")
    for t in f:
        out.write("  facet normal %.6e %.6e %.6e\n    outer loop\n" % tuple(normal(v, t)))
        for i in t:
            out.write("      vertex %.9e %.9e %.9e\n" % v[i])
        out.write("    endloop\n  endfacet\n")
    out.write("endsolid tool\n")
