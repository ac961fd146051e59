// Collision geometry of the links and the candidate contact points sampled on it.
//
// A link's collision geometry is a union of shapes, each placed in the link's frame (the URDF
// link frame of the link a joint moves; struct Body, R_link) by a rigid transform, as the
// URDF's <collision> elements give them:
//   box       size = (x, y, z) edge lengths [m], centred on the shape frame
//   cylinder  size = (radius, length, 0) [m], axis along the shape frame's z, centred
//   sphere    size = (radius, 0, 0) [m], centred
//   mesh      triangles read from a file (STL, OBJ, COLLADA, PLY, ... through Assimp), scaled
//             by size = the URDF's scale, in the shape frame
// A RobotModel keeps the shapes per moving body (fixed links merged into a body bring theirs,
// moved into the body's link frame) and samples their outer surface once, when it is built:
// points with outward unit normals, about `spacing` apart (sample_surface). Points of one
// shape that lie inside another shape of the same body are dropped, so only the union's outer
// surface is left. Everything here allocates and may throw: model construction only, never
// on the real-time path. The sampled points are what the real-time localiser reads.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

namespace safereflex {

struct CollisionShape {
  enum class Kind { box, cylinder, sphere, mesh };
  Kind kind = Kind::sphere;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();  // shape frame in the link frame
  Eigen::Vector3d p = Eigen::Vector3d::Zero();      // [m]
  Eigen::Vector3d size = Eigen::Vector3d::Zero();   // see the header comment
  std::string mesh_file;                            // mesh: the resolved path it was read from
  Eigen::Matrix3Xd vertices;                        // mesh: in the shape frame, scaled [m]
  Eigen::Matrix3Xi triangles;                       // mesh: vertex indices, counter-clockwise seen from outside
  std::string source_link;                          // the URDF link whose <collision> it was
};

// Points on a body's collision surface, in its link frame; column k of `points` and `normals`.
struct SurfaceSamples {
  Eigen::Matrix3Xd points;   // [m]
  Eigen::Matrix3Xd normals;  // outward, unit
  Eigen::VectorXi shape;     // index of the shape each point lies on
  int size() const { return static_cast<int>(points.cols()); }
};

// Read a triangle mesh with Assimp; std::invalid_argument naming the file when it cannot be
// read or holds no triangle. scale: per axis. Vertices are in the file's frame (node transforms
// applied), in the file's units times scale.
CollisionShape read_mesh(const std::string& path, const Eigen::Vector3d& scale);

// Sample the outer surface of the union of `shapes` about `spacing` [m] apart (> 0;
// deterministic: the same shapes and spacing give the same points). std::invalid_argument for a
// spacing that is not finite and > 0, a shape with a size that is not finite and > 0, a shape or
// a body that would take more than 10^6 points, or a body whose points times shapes exceed 10^7
// (a URDF in millimetres read as metres, or a spacing far too fine). A mesh's inside test costs
// O(triangles) per point and is not in that bound: meshes come from the user's files.
SurfaceSamples sample_surface(const std::vector<CollisionShape>& shapes, double spacing);

// True when the point (link frame) lies strictly inside the shape (more than `margin` [m]
// below its surface). A mesh is taken as closed: the parity of a ray's crossings decides.
bool inside(const CollisionShape& shape, const Eigen::Vector3d& point, double margin = 0.0);

// The surface point of the shape nearest to `point` (link frame) and its outward normal; for a
// mesh, the nearest point on its triangles. Used to refine a contact point on the surface.
void project_to_surface(const CollisionShape& shape, const Eigen::Vector3d& point,
                        Eigen::Vector3d& on_surface, Eigen::Vector3d& normal);

// "box", "cylinder", "sphere", "mesh"
const char* to_string(CollisionShape::Kind kind);

}  // namespace safereflex
