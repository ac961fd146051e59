// Collision shapes: mesh reading (Assimp), surface sampling, inside tests, surface projection.
//
// Assimp reads the meshes: it is the mesh reader of the ROS stack (geometric_shapes, RViz,
// MoveIt), of hpp-fcl and Pinocchio's geometry, packaged in Debian (libassimp-dev), and it
// reads every format a URDF names (STL binary and ASCII, COLLADA, OBJ, PLY).
#include "safereflex/model/collision_geometry.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <assimp/Importer.hpp>
#include <assimp/config.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace safereflex {
namespace {

using Vec3 = Eigen::Vector3d;
constexpr double kPi = 3.14159265358979323846;

std::string fmt(double x) {
  std::ostringstream s;
  s.precision(6);
  s << x;
  return s.str();
}

void collect(const aiScene& scene, const aiNode& node, const aiMatrix4x4& parent,
             std::vector<Vec3>& vertices, std::vector<Eigen::Vector3i>& triangles) {
  const aiMatrix4x4 T = parent * node.mTransformation;
  for (unsigned k = 0; k < node.mNumMeshes; ++k) {
    const aiMesh& mesh = *scene.mMeshes[node.mMeshes[k]];
    const int base = static_cast<int>(vertices.size());
    for (unsigned v = 0; v < mesh.mNumVertices; ++v) {
      const aiVector3D x = T * mesh.mVertices[v];
      vertices.emplace_back(x.x, x.y, x.z);
    }
    for (unsigned f = 0; f < mesh.mNumFaces; ++f) {
      const aiFace& face = mesh.mFaces[f];
      if (face.mNumIndices != 3) continue;  // points and lines carry no surface
      triangles.emplace_back(base + static_cast<int>(face.mIndices[0]), base + static_cast<int>(face.mIndices[1]),
                             base + static_cast<int>(face.mIndices[2]));
    }
  }
  for (unsigned c = 0; c < node.mNumChildren; ++c) collect(scene, *node.mChildren[c], T, vertices, triangles);
}

// Ericson, Real-Time Collision Detection, 5.1.5: the point of triangle abc nearest to x.
Vec3 closest_on_triangle(const Vec3& x, const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 ab = b - a, ac = c - a, ax = x - a;
  const double d1 = ab.dot(ax), d2 = ac.dot(ax);
  if (d1 <= 0.0 && d2 <= 0.0) return a;
  const Vec3 bx = x - b;
  const double d3 = ab.dot(bx), d4 = ac.dot(bx);
  if (d3 >= 0.0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) return a + d1 / (d1 - d3) * ab;
  const Vec3 cx = x - c;
  const double d5 = ab.dot(cx), d6 = ac.dot(cx);
  if (d6 >= 0.0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) return a + d2 / (d2 - d6) * ac;
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b);
  const double denom = 1.0 / (va + vb + vc);
  return a + ab * (vb * denom) + ac * (vc * denom);
}

// Moller-Trumbore: does the ray x + t d, t > 0, cross triangle abc?
bool ray_crosses(const Vec3& x, const Vec3& d, const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 e1 = b - a, e2 = c - a, h = d.cross(e2);
  const double det = e1.dot(h);
  if (std::abs(det) < 1e-15) return false;
  const double f = 1.0 / det;
  const Vec3 s = x - a;
  const double u = f * s.dot(h);
  if (u < 0.0 || u > 1.0) return false;
  const Vec3 qv = s.cross(e1);
  const double v = f * d.dot(qv);
  if (v < 0.0 || u + v > 1.0) return false;
  return f * e2.dot(qv) > 0.0;
}

// The most candidate points one shape may take (a shape in mm read as m, or a spacing far too
// fine, would otherwise exhaust memory or overflow the counts), and the most work of one body's
// sampling: its points times its shapes (each point is tested against every other shape).
constexpr double kMaxSamplesPerShape = 1e6;  // also per body
constexpr double kMaxSurfaceWork = 1e7;

// A mesh's surface area [m^2], and the cumulative areas of its triangles into cdf (optional).
double mesh_area(const CollisionShape& s, std::vector<double>* cdf = nullptr) {
  double total = 0.0;
  for (int t = 0; t < s.triangles.cols(); ++t) {
    const Vec3 a = s.vertices.col(s.triangles(0, t)), b = s.vertices.col(s.triangles(1, t)),
               c = s.vertices.col(s.triangles(2, t));
    total += 0.5 * (b - a).cross(c - a).norm();
    if (cdf) cdf->push_back(total);
  }
  return total;
}

// How many points sample_shape makes of the shape at spacing h (an upper bound, in floating
// point: it is checked before any count becomes an int). The sampler's own counts, below.
double sample_count(const CollisionShape& s, double h) {
  const auto at_least = [](double lo, double x) { return std::max(lo, x); };
  switch (s.kind) {
    case CollisionShape::Kind::sphere: return at_least(8.0, std::ceil(4.0 * kPi * s.size[0] * s.size[0] / (h * h)));
    case CollisionShape::Kind::cylinder: {
      const double r = s.size[0], ring = at_least(1.0, std::ceil(2.0 * kPi * r / h));
      return at_least(8.0, ring) * at_least(1.0, std::round(s.size[1] / h)) +
             2.0 * at_least(1.0, std::round(r / h)) * ring;  // side rings, cap rings (each at most `ring`)
    }
    case CollisionShape::Kind::box: {
      double n = 0.0;
      for (int axis = 0; axis < 3; ++axis)
        n += 2.0 * at_least(1.0, std::round(s.size[(axis + 1) % 3] / h)) * at_least(1.0, std::round(s.size[(axis + 2) % 3] / h));
      return n;
    }
    case CollisionShape::Kind::mesh: return at_least(1.0, std::ceil(mesh_area(s) / (h * h)));
  }
  return 0.0;
}

// Points and outward normals of one shape, in its own frame. std::invalid_argument when the
// shape would take more than kMaxSamplesPerShape points, in all or along one direction.
void sample_shape(const CollisionShape& s, double h, std::vector<Vec3>& pts, std::vector<Vec3>& nrm) {
  const auto add = [&](const Vec3& p, const Vec3& n) { pts.push_back(p); nrm.push_back(n); };
  const auto too_many = [&](double count) {
    return std::invalid_argument(std::string(to_string(s.kind)) + " of link '" + s.source_link + "': sampling it " +
                                 fmt(h) + " m apart would take " + fmt(count) + " points (at most " +
                                 fmt(kMaxSamplesPerShape) + " per shape): check the URDF's sizes and scale (metres), "
                                 "or sample more coarsely (RobotModel::with_surface_spacing)");
  };
  const auto steps = [&](double x) {  // a count along one direction, checked before it is an int
    if (!(x <= kMaxSamplesPerShape)) throw too_many(x);
    return static_cast<int>(x);
  };
  if (const double count = sample_count(s, h); !(count <= kMaxSamplesPerShape)) throw too_many(count);
  switch (s.kind) {
    case CollisionShape::Kind::sphere: {  // a Fibonacci lattice: near-uniform, deterministic
      const double r = s.size[0];
      const int N = std::max(8, steps(std::ceil(4.0 * kPi * r * r / (h * h))));
      const double golden = kPi * (3.0 - std::sqrt(5.0));
      for (int i = 0; i < N; ++i) {
        const double z = 1.0 - (2.0 * i + 1.0) / N, rho = std::sqrt(std::max(0.0, 1.0 - z * z));
        const Vec3 n(rho * std::cos(golden * i), rho * std::sin(golden * i), z);
        add(r * n, n);
      }
      break;
    }
    case CollisionShape::Kind::cylinder: {
      const double r = s.size[0], L = s.size[1];
      const int n_theta = std::max(8, steps(std::ceil(2.0 * kPi * r / h)));
      const int n_z = std::max(1, steps(std::round(L / h)));
      for (int j = 0; j < n_z; ++j) {  // the side: staggered rings
        const double z = -0.5 * L + (j + 0.5) * L / n_z;
        for (int i = 0; i < n_theta; ++i) {
          const double t = 2.0 * kPi * (i + 0.5 * (j % 2)) / n_theta;
          const Vec3 n(std::cos(t), std::sin(t), 0.0);
          add(Vec3(r * n.x(), r * n.y(), z), n);
        }
      }
      const int n_r = std::max(1, steps(std::round(r / h)));
      for (const double side : {-1.0, 1.0}) {  // the caps: rings
        for (int m = 0; m < n_r; ++m) {
          const double rho = (m + 0.5) * r / n_r;
          const int k = std::max(1, steps(std::ceil(2.0 * kPi * rho / h)));
          for (int i = 0; i < k; ++i) {
            const double t = 2.0 * kPi * (i + 0.5 * (m % 2)) / k;
            add(Vec3(rho * std::cos(t), rho * std::sin(t), side * 0.5 * L), Vec3(0.0, 0.0, side));
          }
        }
      }
      break;
    }
    case CollisionShape::Kind::box: {
      for (int axis = 0; axis < 3; ++axis) {
        const int a = (axis + 1) % 3, b = (axis + 2) % 3;
        const int na = std::max(1, steps(std::round(s.size[a] / h)));
        const int nb = std::max(1, steps(std::round(s.size[b] / h)));
        for (const double side : {-1.0, 1.0}) {
          for (int i = 0; i < na; ++i)
            for (int j = 0; j < nb; ++j) {
              Vec3 p, n = Vec3::Zero();
              p[axis] = side * 0.5 * s.size[axis];
              p[a] = -0.5 * s.size[a] + (i + 0.5) * s.size[a] / na;
              p[b] = -0.5 * s.size[b] + (j + 0.5) * s.size[b] / nb;
              n[axis] = side;
              add(p, n);
            }
        }
      }
      break;
    }
    case CollisionShape::Kind::mesh: {  // area-uniform: the CDF of triangle areas, an R2 sequence inside
      const int T = static_cast<int>(s.triangles.cols());
      std::vector<double> cdf;
      cdf.reserve(T);
      const double total = mesh_area(s, &cdf);
      const int N = std::max(1, steps(std::ceil(total / (h * h))));
      const double g1 = 0.7548776662466927, g2 = 0.5698402909980532;  // R2 sequence (plastic number)
      for (int k = 0; k < N; ++k) {
        const double u = (k + 0.5) / N * total;
        const int t = std::min(T - 1, static_cast<int>(std::lower_bound(cdf.begin(), cdf.end(), u) - cdf.begin()));
        const Vec3 a = s.vertices.col(s.triangles(0, t)), b = s.vertices.col(s.triangles(1, t)),
                   c = s.vertices.col(s.triangles(2, t));
        const Vec3 n = (b - a).cross(c - a);
        if (!(n.norm() > 0.0)) continue;  // a degenerate triangle has no normal
        double x = std::fmod(0.5 + g1 * (k + 1), 1.0), y = std::fmod(0.5 + g2 * (k + 1), 1.0);
        if (x + y > 1.0) x = 1.0 - x, y = 1.0 - y;  // fold the square onto the triangle
        add(a + x * (b - a) + y * (c - a), n.normalized());
      }
      break;
    }
  }
}

void check_shape(const CollisionShape& s) {
  const std::string what = std::string(to_string(s.kind)) + " of link '" + s.source_link + "'";
  const auto positive = [&](double v, const char* name) {
    if (!(std::isfinite(v) && v > 0.0))
      throw std::invalid_argument(what + ": " + name + " must be finite and > 0, got " + fmt(v));
  };
  switch (s.kind) {
    case CollisionShape::Kind::sphere: positive(s.size[0], "radius"); break;
    case CollisionShape::Kind::cylinder: positive(s.size[0], "radius"); positive(s.size[1], "length"); break;
    case CollisionShape::Kind::box:
      for (int a = 0; a < 3; ++a) positive(s.size[a], "each box size");
      break;
    case CollisionShape::Kind::mesh:
      if (s.triangles.cols() == 0) throw std::invalid_argument(what + " (" + s.mesh_file + "): no triangle");
      break;
  }
  if (!s.R.allFinite() || !s.p.allFinite()) throw std::invalid_argument(what + ": its origin is not finite");
}

}  // namespace

const char* to_string(CollisionShape::Kind kind) {
  switch (kind) {
    case CollisionShape::Kind::box: return "box";
    case CollisionShape::Kind::cylinder: return "cylinder";
    case CollisionShape::Kind::sphere: return "sphere";
    case CollisionShape::Kind::mesh: return "mesh";
  }
  return "?";
}

CollisionShape read_mesh(const std::string& path, const Eigen::Vector3d& scale) {
  Assimp::Importer importer;
  // URDF meshes are z-up: keep COLLADA's unit scale but not Assimp's rotation to y-up
  importer.SetPropertyBool(AI_CONFIG_IMPORT_COLLADA_IGNORE_UP_DIRECTION, true);
  const aiScene* scene = importer.ReadFile(path, aiProcess_Triangulate | aiProcess_JoinIdenticalVertices);
  if (!scene || !scene->mRootNode)
    throw std::invalid_argument(path + ": cannot read the mesh: " + importer.GetErrorString());
  std::vector<Vec3> vertices;
  std::vector<Eigen::Vector3i> triangles;
  collect(*scene, *scene->mRootNode, aiMatrix4x4(), vertices, triangles);
  if (triangles.empty()) throw std::invalid_argument(path + ": the mesh has no triangle");
  if (!(scale.allFinite() && (scale.array() > 0.0).all()))
    throw std::invalid_argument(path + ": mesh scale must be finite and > 0 on each axis, got (" + fmt(scale[0]) +
                                ", " + fmt(scale[1]) + ", " + fmt(scale[2]) + ")");
  CollisionShape s;
  s.kind = CollisionShape::Kind::mesh;
  s.size = scale;
  s.mesh_file = path;
  s.vertices.resize(3, static_cast<Eigen::Index>(vertices.size()));
  for (size_t v = 0; v < vertices.size(); ++v) s.vertices.col(static_cast<Eigen::Index>(v)) = scale.cwiseProduct(vertices[v]);
  s.triangles.resize(3, static_cast<Eigen::Index>(triangles.size()));
  for (size_t t = 0; t < triangles.size(); ++t) s.triangles.col(static_cast<Eigen::Index>(t)) = triangles[t];
  // a negative scale on an odd number of axes mirrors the mesh: not accepted above, so the
  // winding (outward normals) is the file's
  return s;
}

bool inside(const CollisionShape& s, const Eigen::Vector3d& point, double margin) {
  const Vec3 x = s.R.transpose() * (point - s.p);
  switch (s.kind) {
    case CollisionShape::Kind::sphere: return x.norm() < s.size[0] - margin;
    case CollisionShape::Kind::cylinder:
      return std::abs(x.z()) < 0.5 * s.size[1] - margin && x.head<2>().norm() < s.size[0] - margin;
    case CollisionShape::Kind::box:
      return ((x.cwiseAbs() - 0.5 * s.size).array() < -margin).all();
    case CollisionShape::Kind::mesh: {
      const Vec3 d = Vec3(0.5772, 0.6133, 0.5390).normalized();  // a direction no mesh edge is likely to hold
      int crossings = 0;
      for (Eigen::Index t = 0; t < s.triangles.cols(); ++t)
        crossings += ray_crosses(x, d, s.vertices.col(s.triangles(0, t)), s.vertices.col(s.triangles(1, t)),
                                 s.vertices.col(s.triangles(2, t)));
      if (crossings % 2 == 0) return false;
      if (margin <= 0.0) return true;
      Vec3 y, n;
      project_to_surface(s, point, y, n);
      return (y - point).norm() > margin;
    }
  }
  return false;
}

void project_to_surface(const CollisionShape& s, const Eigen::Vector3d& point, Eigen::Vector3d& on_surface,
                        Eigen::Vector3d& normal) {
  const Vec3 x = s.R.transpose() * (point - s.p);
  Vec3 y, n;
  switch (s.kind) {
    case CollisionShape::Kind::sphere: {
      const double d = x.norm();
      n = d > 0.0 ? Vec3(x / d) : Vec3::UnitZ();
      y = s.size[0] * n;
      break;
    }
    case CollisionShape::Kind::cylinder: {
      const double r = s.size[0], half = 0.5 * s.size[1], rho = x.head<2>().norm();
      const Eigen::Vector2d radial = rho > 0.0 ? Eigen::Vector2d(x.head<2>() / rho) : Eigen::Vector2d::UnitX();
      // nearest point on the side (z clamped to the cylinder) and on the nearer cap (rho clamped)
      const Vec3 side(r * radial.x(), r * radial.y(), std::clamp(x.z(), -half, half));
      const double zc = x.z() >= 0.0 ? half : -half, rc = std::min(rho, r);
      const Vec3 cap(rc * radial.x(), rc * radial.y(), zc);
      if ((side - x).squaredNorm() <= (cap - x).squaredNorm()) {
        y = side;
        n = Vec3(radial.x(), radial.y(), 0.0);
      } else {
        y = cap;
        n = Vec3(0.0, 0.0, x.z() >= 0.0 ? 1.0 : -1.0);
      }
      break;
    }
    case CollisionShape::Kind::box: {
      const Vec3 half = 0.5 * s.size;
      const Vec3 excess = x.cwiseAbs() - half;
      int a = 0;
      if (excess.maxCoeff() > 0.0) {  // outside: clamp; the normal along the most exceeded axis
        excess.maxCoeff(&a);
        y = x.cwiseMax(-half).cwiseMin(half);
      } else {  // inside: out through the nearest face
        excess.maxCoeff(&a);
        y = x;
        y[a] = x[a] >= 0.0 ? half[a] : -half[a];
      }
      n = Vec3::Zero();
      n[a] = x[a] >= 0.0 ? 1.0 : -1.0;
      break;
    }
    case CollisionShape::Kind::mesh: {
      double best = std::numeric_limits<double>::infinity();
      y = x;
      n = Vec3::UnitZ();
      for (Eigen::Index t = 0; t < s.triangles.cols(); ++t) {
        const Vec3 a = s.vertices.col(s.triangles(0, t)), b = s.vertices.col(s.triangles(1, t)),
                   c = s.vertices.col(s.triangles(2, t));
        const Vec3 z = closest_on_triangle(x, a, b, c);
        const double d2 = (z - x).squaredNorm();
        const Vec3 fn = (b - a).cross(c - a);
        if (d2 < best && fn.norm() > 0.0) {
          best = d2;
          y = z;
          n = fn.normalized();
        }
      }
      break;
    }
  }
  on_surface = s.R * y + s.p;
  normal = s.R * n;
}

SurfaceSamples sample_surface(const std::vector<CollisionShape>& shapes, double spacing) {
  if (!(std::isfinite(spacing) && spacing > 0.0))
    throw std::invalid_argument("surface spacing: expected a finite distance > 0 [m], got " + fmt(spacing));
  double points = 0.0;
  for (const CollisionShape& s : shapes) {
    check_shape(s);
    points += sample_count(s, spacing);
  }
  if (const double work = points * static_cast<double>(shapes.size());
      !(points <= kMaxSamplesPerShape && work <= kMaxSurfaceWork))
    throw std::invalid_argument("link '" + shapes[0].source_link + "': its " + std::to_string(shapes.size()) +
                                " collision shapes sampled " + fmt(spacing) + " m apart would take " + fmt(points) +
                                " points, each tested against every shape (at most " + fmt(kMaxSamplesPerShape) +
                                " points and " + fmt(kMaxSurfaceWork) +
                                " tests): check the URDF's sizes and scale (metres), or sample more coarsely");
  std::vector<Vec3> P, N;
  std::vector<int> S;
  for (size_t k = 0; k < shapes.size(); ++k) {
    std::vector<Vec3> pts, nrm;
    sample_shape(shapes[k], spacing, pts, nrm);
    for (size_t i = 0; i < pts.size(); ++i) {
      const Vec3 p = shapes[k].R * pts[i] + shapes[k].p;
      bool covered = false;  // inside another shape of the union: not on its outer surface
      for (size_t o = 0; o < shapes.size() && !covered; ++o) covered = o != k && inside(shapes[o], p, 1e-9);
      if (covered) continue;
      P.push_back(p);
      N.push_back(shapes[k].R * nrm[i]);
      S.push_back(static_cast<int>(k));
    }
  }
  SurfaceSamples out;
  out.points.resize(3, static_cast<Eigen::Index>(P.size()));
  out.normals.resize(3, static_cast<Eigen::Index>(P.size()));
  out.shape.resize(static_cast<Eigen::Index>(P.size()));
  for (size_t i = 0; i < P.size(); ++i) {
    out.points.col(static_cast<Eigen::Index>(i)) = P[i];
    out.normals.col(static_cast<Eigen::Index>(i)) = N[i];
    out.shape[static_cast<Eigen::Index>(i)] = S[i];
  }
  return out;
}

}  // namespace safereflex
