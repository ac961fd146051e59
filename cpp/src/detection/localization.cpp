#include "safereflex/detection/localization.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "../config_checks.hpp"

namespace safereflex {
namespace {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kDeterminedJoints = 5;  // joints carrying the contact for one sample to fix the point
constexpr double kWindowStep = 5e-4;  // [m] the window refinement's last step
constexpr int kWindowSteps = 12;      // the window refinement's steps per call

// Two unit vectors spanning the plane normal to n.
void tangents(const Vec3& n, Vec3& t1, Vec3& t2) {
  const Vec3 e = std::abs(n.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  t1 = n.cross(e).normalized();
  t2 = n.cross(t1);
}

// The nearest point of the union's outer surface: the nearest projection onto a shape that no
// other shape covers; false (p, n untouched) when every projection is covered, at a seam
// (bounded: one projection and one inside test per shape pair).
bool project_to_union(const std::vector<CollisionShape>& shapes, const Vec3& x, Vec3& p, Vec3& n) {
  double best = kInf;
  for (size_t k = 0; k < shapes.size(); ++k) {
    Vec3 y, m;
    project_to_surface(shapes[k], x, y, m);
    const double d = (y - x).squaredNorm();
    if (d >= best) continue;
    bool covered = false;
    for (size_t o = 0; o < shapes.size() && !covered; ++o) covered = o != k && inside(shapes[o], y, 1e-9);
    if (!covered) best = d, p = y, n = m;
  }
  return best < kInf;
}

// Row j of A(d) = J_p,v^T: the linear Jacobian column j at the offset d from the link frame
// origin, J_v,j + J_w,j x d (J at that origin, 6 x n, angular rows first).
template <class Jacobian>
Vec3 row_of(const Jacobian& J, int j, const Vec3& d) {
  return J.col(j).template tail<3>() + J.col(j).template head<3>().cross(d);
}

// One sample weighted for the fit: J's columns 0..link and r scaled by 1 / sigma_j (whiten),
// r into rw; returns the weighted squared residual beyond the link.
template <class Jacobian, class Out>
double weigh_sample(Jacobian&& J, const Eigen::Ref<const Eigen::VectorXd>& r, const Eigen::VectorXd& whiten, int link,
                    Out&& rw) {
  for (int j = 0; j <= link; ++j) J.col(j) *= whiten[j];
  rw = r.cwiseProduct(whiten);
  return rw.tail(r.size() - link - 1).squaredNorm();
}

}  // namespace

void LocalizationOptions::validate(int n) const {
  using detail::Bound;
  const auto refuse = [](const char* field, double v, const char* wanted) {
    throw ConfigError(field, std::string(field) + " = " + detail::number(v) + ": expected " + wanted);
  };
  if (!(friction_coefficient >= 0.0)) refuse("friction_coefficient", friction_coefficient, "mu >= 0 (inf: a half-space)");
  detail::check_scalar("region_radius", region_radius, Bound::positive, "[m]");
  if (!(std::isfinite(ambiguity_ratio) && ambiguity_ratio >= 1.0)) refuse("ambiguity_ratio", ambiguity_ratio, "a finite ratio >= 1");
  detail::check_scalar("residual_floor", residual_floor, Bound::nonnegative, "[N m, or sigmas with residual_noise]");
  detail::check_scalar("relative_floor", relative_floor, Bound::nonnegative, "[-]");
  if (restarts < 1 || restarts > kMaxRestarts) refuse("restarts", restarts, "a count in [1, 16]");
  if (refine_iterations < 0) refuse("refine_iterations", refine_iterations, "a count >= 0");
  if (!(forgetting > 0.0 && forgetting <= 1.0)) refuse("forgetting", forgetting, "a factor in (0, 1]");
  if (window != 0 && (window < 2 || window > kMaxWindow)) refuse("window", window, "0 (off) or a count in [2, 64]");
  if (residual_noise.size() != 0) {
    if (residual_noise.size() != n)
      throw ConfigError("residual_noise", "residual_noise: expected " + std::to_string(n) +
                                              " standard deviations (one per joint) or none, got " +
                                              std::to_string(residual_noise.size()));
    detail::check_vector("residual_noise", residual_noise, n, Bound::positive, "[N m]");
  }
}

ContactLocalizer::ContactLocalizer(std::shared_ptr<const RobotModel> model, const LocalizationOptions& options)
    : options_(options), dyn_(std::move(model)), J_(6, dyn_.dof()), r_(dyn_.dof()) {
  if (dyn_.dof() > kMaxLocalizedJoints)
    throw std::invalid_argument("ContactLocalizer: model " + dyn_.model().name() + " has " + std::to_string(dyn_.dof()) +
                                " joints; at most " + std::to_string(kMaxLocalizedJoints) + " (candidate_links is a 32-bit set)");
  options.validate(dyn_.dof());
  int most = 0;
  offset_.assign(dyn_.dof() + 1, 0);
  for (int i = 0; i < dyn_.dof(); ++i) {
    most = std::max(most, dyn_.model().surface(i).size());
    offset_[i + 1] = offset_[i] + dyn_.model().surface(i).size();
  }
  whiten_.setOnes(dyn_.dof());
  if (options.residual_noise.size() != 0) whiten_ = options.residual_noise.cwiseInverse();
  cost_.setZero(most);
  total_.setZero(offset_.back());
  weight_.assign(dyn_.dof(), 0.0);
  samples_.assign(dyn_.dof(), 0);
  tried_.assign(dyn_.dof(), ContactLocation{});
  const int n = dyn_.dof(), slots = options.window + 1;  // the stored samples and the current one
  win_q_.setZero(n, options.window);
  win_r_.setZero(n, options.window);
  win_J_.setZero(6, n * slots);
  win_R_.setZero(3, 3 * slots);
  win_rw_.setZero(n, slots);
  win_tail2_.setZero(slots);
  J_.setZero();
  r_.setZero();
}

void ContactLocalizer::reset() {
  total_.setZero();
  std::fill(weight_.begin(), weight_.end(), 0.0);
  std::fill(samples_.begin(), samples_.end(), 0);
  win_count_ = 0;
  win_seen_ = 0;
  win_stride_ = 1;
  win_current_stored_ = false;
  warm_link_ = -1;
}

void ContactLocalizer::prepare(In q, In r, int link) {
  (void)dyn_.link_pose(q, link, R_, o_, J_);  // checked by the caller
  // whitening: every row j of r ~ J_p^T F weighed by 1 / sigma_j
  tail2_ = weigh_sample(J_, r, whiten_, link, r_);
  link_ = link;
  r2_ = r_.squaredNorm();
  raw_tail2_ = r.tail(r.size() - link - 1).squaredNorm();
  raw_r2_ = r.squaredNorm();
}

// Row j of A(d) = J_p,v^T (weighted): the linear Jacobian column j at the offset d from the link
// frame origin, J_v,j + J_w,j x d.
Vec3 ContactLocalizer::row(int j, const Vec3& d) const { return row_of(J_, j, d); }

// Inside the friction cone around -n: pushing into the surface (F.a >= 0, a = -n) within mu.
bool ContactLocalizer::in_cone(const Vec3& F, const Vec3& n) const {
  const double Fa = -F.dot(n);
  return Fa >= 0.0 && (F + Fa * n).norm() <= options_.friction_coefficient * Fa;
}

// min || r_{0..link} - A(d) F ||^2 over F in the friction cone around -n (see the header).
ContactLocalizer::Fit ContactLocalizer::fit_at(const JRef& J, In r, const Vec3& d, const Vec3& n) const {
  Mat3 H = Mat3::Zero();
  Vec3 g = Vec3::Zero();
  double rr = 0.0;
  for (int j = 0; j <= link_; ++j) {
    const Vec3 a = row_of(J, j, d);
    H.noalias() += a * a.transpose();
    g.noalias() += a * r[j];
    rr += r[j] * r[j];
  }
  const double lambda2 = 1e-12 * H.trace() + 1e-300;
  const Vec3 F0 = (H + lambda2 * Mat3::Identity()).llt().solve(g);
  // Euclidean projection onto the cone {F : |F_t| <= mu F.a}, a = -n
  const double mu = options_.friction_coefficient;
  const Vec3 a = -n;
  const double Fa = F0.dot(a);
  const Vec3 Ft = F0 - Fa * a;
  const double t = Ft.norm();
  Vec3 F = F0;
  if (!in_cone(F0, n)) {
    if (std::isinf(mu))
      F = Ft;  // the half-space F.a >= 0: drop the pulling part
    else if (mu * t <= -Fa)
      F.setZero();
    else
      F = (Fa + mu * t) / (1.0 + mu * mu) * (a + (t > 0.0 ? Vec3(mu / t * Ft) : Vec3::Zero()));
    // the best magnitude along the projected direction
    const double HFF = F.dot(H * F);
    F = HFF > 0.0 ? Vec3(std::max(0.0, g.dot(F) / HFF) * F) : Vec3::Zero();
  }
  return {F, std::max(0.0, rr - 2.0 * g.dot(F) + F.dot(H * F))};
}

void ContactLocalizer::scan() {
  const SurfaceSamples& s = dyn_.model().surface(link_);
  for (int c = 0; c < s.size(); ++c) {
    const Vec3 d = R_ * s.points.col(c), n = R_ * s.normals.col(c);
    cost_[c] = fit_at(d, n).cost + tail2_;
  }
}

// Levenberg-Marquardt from a candidate: (p, nl, fit) in, refined out (kept when it fits better).
void ContactLocalizer::refine(int candidate, Vec3& p, Vec3& nl, Fit& fit) const {
  const RobotModel& m = dyn_.model();
  const SurfaceSamples& s = m.surface(link_);
  p = s.points.col(candidate), nl = s.normals.col(candidate);
  fit = fit_at(R_ * p, R_ * nl);
  // Levenberg-Marquardt on (u, F): the point d = d0 + u1 t1 + u2 t2 in the tangent plane,
  // projected back onto the shape after each step; rho(u, F) = r - J_v^T F - J_w^T (d x F),
  // d rho / d F = -A(d), d rho / d u_k = J_w^T (F x t_k).
  using Mat5 = Eigen::Matrix<double, 5, 5>;
  using Vec5 = Eigen::Matrix<double, 5, 1>;
  const std::vector<CollisionShape>& shapes = m.collision(link_);
  const double step_max = m.surface_spacing();
  Vec3 F = fit.F;

  const auto cost_of = [&](const Vec3& d, const Vec3& f) {
    double e = 0.0;
    for (int j = 0; j <= link_; ++j) e += std::pow(r_[j] - row(j, d).dot(f), 2);
    return e;
  };
  double e = cost_of(R_ * p, F), damping = 1e-6;
  Vec3 nl_before = nl;  // the normal of the last step's tangent plane
  const double converged = 1e-24 * r2_;  // e below it: exact to rounding, stop
  for (int it = 0; it < options_.refine_iterations && e > converged; ++it) {
    const Vec3 d0 = R_ * p, n = R_ * nl;
    Vec3 t1, t2;
    tangents(n, t1, t2);
    Mat5 N = Mat5::Zero();
    Vec5 b = Vec5::Zero();
    for (int j = 0; j <= link_; ++j) {
      const Vec3 w = J_.col(j).head<3>(), a = row(j, d0);
      const double rho = r_[j] - a.dot(F);
      Vec5 c;
      c << w.dot(F.cross(t1)), w.dot(F.cross(t2)), -a;
      N.noalias() += c * c.transpose();
      b.noalias() += c * rho;
    }
    bool improved = false;
    for (int tries = 0; tries < 6 && !improved; ++tries, damping *= 10.0) {
      const Vec5 x = -(N + damping * (N.diagonal().maxCoeff() + 1e-300) * Mat5::Identity()).llt().solve(b);
      Eigen::Vector2d u = x.head<2>();
      if (u.norm() > step_max) u *= step_max / u.norm();
      Vec3 p_new, n_new;
      if (!project_to_union(shapes, R_.transpose() * (d0 + u[0] * t1 + u[1] * t2), p_new, n_new)) continue;
      const Vec3 F_new = F + x.tail<3>();
      const double e_new = cost_of(R_ * p_new, F_new);
      if (e_new < e) nl_before = nl, p = p_new, nl = n_new, F = F_new, e = e_new, improved = true;
    }
    damping = std::max(1e-9, damping / 100.0);
    if (!improved) break;
  }
  // the force at the refined point, in the friction cone (the candidate's when that fits better).
  // A point on an edge has the normals of both faces: also try those of the last step's plane
  // and of the surface seen from 1 mm against the force (the face the force pushes into).
  Fit refined = fit_at(R_ * p, R_ * nl);
  Vec3 n_push = nl_before, y;
  if (F.norm() > 0.0 && !project_to_union(shapes, p - 1e-3 * (R_.transpose() * F.normalized()), y, n_push))
    n_push = nl_before;
  for (const Vec3& n_other : {nl_before, n_push})
    if (const Fit other = fit_at(R_ * p, R_ * n_other); other.cost < refined.cost) refined = other, nl = n_other;
  // with fewer than 3 joints the least-squares F is the minimum-norm one, which may leave the
  // cone although another F (the one refined along with the point) fits inside it
  for (const Vec3& n_other : {nl, nl_before, n_push})
    if (e < refined.cost && in_cone(F, R_ * n_other)) refined = {F, e}, nl = n_other;
  if (refined.cost <= fit.cost) {
    fit = refined;
  } else {
    p = s.points.col(candidate), nl = s.normals.col(candidate);
  }
}

// The sample into the window, kept evenly spread over the contact: every win_stride_-th sample
// since the reset; when the window is full, every other one is dropped and the stride doubles.
void ContactLocalizer::remember(In q, In r) {
  win_current_stored_ = false;
  const int W = options_.window;
  if (W == 0) return;
  const std::int64_t seen = win_seen_++;
  if (seen % win_stride_ != 0) return;
  if (win_count_ == W) {
    for (int k = 1; 2 * k < W; ++k) win_q_.col(k) = win_q_.col(2 * k), win_r_.col(k) = win_r_.col(2 * k);
    win_count_ = (W + 1) / 2;
    win_stride_ *= 2;
    if (seen % win_stride_ != 0) return;
  }
  win_q_.col(win_count_) = q;
  win_r_.col(win_count_) = r;
  ++win_count_;
  win_current_stored_ = true;
}

// The window's stored samples, and the current (prepared) one unless it is the last stored, on
// link_: J at the link frame origin, R, r and the tail beyond the link, weighted as prepare().
int ContactLocalizer::prepare_window() {
  const int n = dyn_.dof();
  int count = 0;
  for (; count < win_count_; ++count) {
    Mat3 R;
    Vec3 o;
    (void)dyn_.link_pose(win_q_.col(count), link_, R, o, win_J_.middleCols(count * n, n));  // checked when stored
    win_R_.middleCols<3>(3 * count) = R;
    win_tail2_[count] = weigh_sample(win_J_.middleCols(count * n, n), win_r_.col(count), whiten_, link_, win_rw_.col(count));
  }
  if (!win_current_stored_) {  // J_ and r_ are weighted already
    win_J_.middleCols(count * n, n) = J_;
    win_R_.middleCols<3>(3 * count) = R_;
    win_rw_.col(count) = r_;
    win_tail2_[count] = tail2_;
    ++count;
  }
  return count;
}

// The window's summed fit at the point p with the outward normal nl (link frame), each sample's
// force in its friction cone.
double ContactLocalizer::window_cost(int count, const Vec3& p, const Vec3& nl) const {
  const int n = dyn_.dof();
  double e = 0.0;
  for (int k = 0; k < count; ++k) {
    const Mat3 R = win_R_.middleCols<3>(3 * k);
    e += fit_at(win_J_.middleCols(k * n, n), win_rw_.col(k), R * p, R * nl).cost + win_tail2_[k];
  }
  return e;
}

// A compass search over the window from (p, nl) with the first step h: the summed friction-cone
// fit (window_cost, `cost` in and out) of the point moved by h along 8 directions of its tangent
// plane and projected back onto the surface; the best move that lowers it is taken (and the
// next step may double, up to half a spacing: along a valley), else h halves, down to
// kWindowStep, for at most kWindowSteps steps per call (the search continues on the next call
// from where it stopped: finish()). Derivative-free on purpose: with 3 joints each sample's
// 3 x 3 least squares fits any point exactly, so the cone is all that tells points apart, and
// it has no useful gradient.
void ContactLocalizer::refine_window(int count, Vec3& p, Vec3& nl, double& cost, double h) const {
  const RobotModel& m = dyn_.model();
  const std::vector<CollisionShape>& shapes = m.collision(link_);
  const double h_max = 0.5 * m.surface_spacing();
  for (int it = 0; it < kWindowSteps && h >= kWindowStep; ++it) {
    Vec3 t1, t2;
    tangents(nl, t1, t2);
    const Vec3 a = (t1 + t2) * std::sqrt(0.5), b = (t1 - t2) * std::sqrt(0.5);
    Vec3 best_p = p, best_n = nl;
    double best = cost;
    for (const Vec3& dir : {t1, Vec3(-t1), t2, Vec3(-t2), a, Vec3(-a), b, Vec3(-b)}) {
      Vec3 pn, nn;
      if (!project_to_union(shapes, p + h * dir, pn, nn)) continue;
      if (const double e = window_cost(count, pn, nn); e < best) best = e, best_p = pn, best_n = nn;
    }
    if (best < cost) {
      p = best_p, nl = best_n, cost = best;
      h = std::min(2.0 * h, h_max);
    } else {
      h *= 0.5;
    }
  }
}

// The answer from the candidates' scores: the best, refined from the `restarts` best starts at
// least two spacings apart (a start near a shape's edge can stall in a local minimum), on the
// current sample or over the window.
void ContactLocalizer::finish(const double* score, Refinement how, ContactLocation& out) {
  const RobotModel& m = dyn_.model();
  const SurfaceSamples& s = m.surface(link_);
  const double apart = 2.0 * m.surface_spacing();
  int best = 0;
  for (int c = 1; c < s.size(); ++c)
    if (score[c] < score[best]) best = c;
  Vec3 p = s.points.col(best), nl = s.normals.col(best);
  Fit fit = fit_at(R_ * p, R_ * nl);
  const int window = how == Refinement::window ? prepare_window() : 0;
  if (how == Refinement::window && window < 2) how = Refinement::none;  // nothing to refine over
  if (how != Refinement::none) {
    int starts[kMaxRestarts];
    int count = 0;
    for (; count < options_.restarts; ++count) {  // the next best start away from the ones taken
      int next = -1;
      for (int c = 0; c < s.size(); ++c) {
        bool near = false;
        for (int k = 0; k < count && !near; ++k) near = (s.points.col(c) - s.points.col(starts[k])).norm() < apart;
        if (!near && (next < 0 || score[c] < score[next])) next = c;
      }
      if (next < 0) break;
      starts[count] = next;
    }
    if (how == Refinement::sample) {
      double best_cost = kInf;
      for (int k = 0; k < count; ++k) {
        Vec3 pk, nk;
        Fit fk;
        refine(starts[k], pk, nk, fk);
        if (fk.cost < best_cost) best_cost = fk.cost, p = pk, nl = nk, fit = fk, best = starts[k];
      }
    } else {  // the compass search from the best over the window of the grid starts and the last answer
      const double h_first = 0.5 * m.surface_spacing();
      double cost = kInf, h = h_first;
      for (int k = 0; k < count; ++k)
        if (const double e = window_cost(window, s.points.col(starts[k]), s.normals.col(starts[k])); e < cost)
          cost = e, p = s.points.col(starts[k]), nl = s.normals.col(starts[k]), best = starts[k];
      if (warm_link_ == link_)
        if (const double e = window_cost(window, warm_point_, warm_normal_); e < cost)
          cost = e, p = warm_point_, nl = warm_normal_, h = 0.25 * h_first;
      refine_window(window, p, nl, cost, h);
      warm_point_ = p, warm_normal_ = nl, warm_link_ = link_;
      fit = fit_at(R_ * p, R_ * nl);  // the force now
    }
  }
  // conditioning of A(p) at the answer
  Mat3 H = Mat3::Zero();
  for (int j = 0; j <= link_; ++j) {
    const Vec3 a = row(j, R_ * p);
    H.noalias() += a * a.transpose();
  }
  const Vec3 ev = Eigen::SelfAdjointEigenSolver<Mat3>(H, Eigen::EigenvaluesOnly).eigenvalues().cwiseMax(0.0);
  out.condition = link_ + 1 >= 3 && ev[0] > 0.0 ? std::sqrt(ev[2] / ev[0]) : kInf;
  out.found = true;
  out.link = link_;
  out.candidate_links = std::uint32_t{1} << link_;
  out.candidate = best;
  out.point = p;
  out.normal = nl;
  out.point_world = o_ + R_ * p;
  out.force = fit.F;
  out.weighted_residual = std::sqrt(fit.cost + tail2_);
  double raw = raw_tail2_;  // the same residual in N m
  for (int j = 0; j <= link_; ++j) {
    const double e = (r_[j] - row(j, R_ * p).dot(fit.F)) / whiten_[j];
    raw += e * e;
  }
  out.fit_residual = std::sqrt(raw);
  out.relative_residual = raw_r2_ > 0.0 ? out.fit_residual / std::sqrt(raw_r2_) : 0.0;
}

namespace {
// The lowest score farther than radius from p (link frame) among the candidates: (score, distance).
std::pair<double, double> second_region(const SurfaceSamples& s, const double* score, const Vec3& p, double radius) {
  double best = kInf, dist = 0.0;
  for (int c = 0; c < s.size(); ++c) {
    const double d = (s.points.col(c) - p).norm();
    if (d > radius && score[c] < best) best = score[c], dist = d;
  }
  return {best, dist};
}
}  // namespace

// The answer on link_ (prepared) from one sample's costs, with its ambiguity.
void ContactLocalizer::locate_prepared(ContactLocation& out) {
  const SurfaceSamples& s = dyn_.model().surface(link_);
  out = ContactLocation{};
  out.link = link_;
  if (s.size() == 0 || r2_ == 0.0) return;
  scan();
  finish(cost_.data(), Refinement::sample, out);
  const auto [second, dist] = second_region(s, cost_.data(), out.point, options_.region_radius);
  out.second_residual = std::sqrt(second);
  out.second_distance = dist;
  const double ratio = options_.ambiguity_ratio, floor = options_.relative_floor;
  // grid against grid: the best start's own candidate score, not its refined fit (the second
  // region is not refined)
  out.ambiguous = link_ + 1 < kDeterminedJoints ||
                  out.second_residual <= ratio * std::sqrt(cost_[out.candidate]) + floor * std::sqrt(r2_);
  out.samples = 1;
}

// One sample's costs e [N m^2] into link_'s (prepared) accumulated scores: the sum of squared
// residuals, the log-likelihood of a fixed Gaussian residual noise (the contact particle
// filter's measurement model), so the samples with the stronger contact count more.
void ContactLocalizer::accumulate_prepared() {
  const int N = dyn_.model().surface(link_).size();
  if (N == 0 || r2_ == 0.0) return;
  scan();
  auto total = total_.segment(offset_[link_], N);
  const double f = options_.forgetting;
  total = f * total + cost_.head(N);
  weight_[link_] = f * weight_[link_] + 1.0;
  ++samples_[link_];
}

// The answer on link_ (prepared, with this sample's r) from its accumulated scores.
void ContactLocalizer::answer_prepared(ContactLocation& out) {
  const SurfaceSamples& s = dyn_.model().surface(link_);
  out = ContactLocation{};
  out.link = link_;
  if (s.size() == 0 || samples_[link_] == 0 || r2_ == 0.0) return;
  const double* total = total_.data() + offset_[link_];
  // the window needs each sample's force determined (3 joints or more) to judge a point by its cone
  const Refinement how = link_ + 1 >= kDeterminedJoints               ? Refinement::sample
                         : options_.window > 0 && link_ + 1 >= 3 ? Refinement::window
                                                                 : Refinement::none;
  finish(total, how, out);
  // the accumulated scores are weighted sums of squared residuals: their RMS per sample [N m]
  const double weight = weight_[link_], first = std::sqrt(best_score(link_) / weight);
  const auto [second, dist] = second_region(s, total, out.point, options_.region_radius);
  const double ratio = options_.ambiguity_ratio, floor = options_.relative_floor;
  out.second_residual = std::sqrt(second / weight);
  out.second_distance = dist;
  out.ambiguous = out.second_residual <= ratio * first + floor * std::sqrt(r2_);
  out.samples = samples_[link_];
}

double ContactLocalizer::best_score(int link) const {
  const int N = dyn_.model().surface(link).size();
  return N == 0 ? kInf : total_.segment(offset_[link], N).minCoeff();
}

Status ContactLocalizer::check(In q, In r, int link) const {
  const int n = dyn_.dof();
  if (q.size() != n || r.size() != n || link < 0 || link >= n) return Status::wrong_size;
  if (!q.allFinite() || !r.allFinite()) return Status::not_finite;
  return Status::ok;
}

Status ContactLocalizer::localize(In q, In r, int link, ContactLocation& out) {
  if (Status st = check(q, r, link); st != Status::ok) return st;
  prepare(q, r, link);
  locate_prepared(out);
  return Status::ok;
}

// The most proximal link in first..dof()-1 whose fit (fit(l) >= 0, or < 0 for no answer) is
// within residual_floor of the best one: a contact on a proximal link leaves the later joints'
// residuals at noise level, which a point on a distal link can match as well, while a distal
// contact shows in the distal joints above the noise.
void ContactLocalizer::set_candidates(std::uint32_t within, ContactLocation& out) {
  out.candidate_links = within;
  out.link_ambiguous = (within & (within - 1)) != 0;  // more than one bit
}

template <class FitOf>
int ContactLocalizer::most_proximal_fit(int first, FitOf fit, std::uint32_t& within) const {
  double best = kInf;
  for (int l = first; l < dyn_.dof(); ++l)
    if (fit(l) >= 0.0) best = std::min(best, fit(l));
  int chosen = -1;
  within = 0;
  for (int l = first; l < dyn_.dof(); ++l)
    if (fit(l) >= 0.0 && fit(l) <= best + options_.residual_floor) {
      if (chosen < 0) chosen = l;
      within |= std::uint32_t{1} << l;
    }
  return chosen < 0 ? first : chosen;
}

Status ContactLocalizer::localize_from(In q, In r, int first_link, ContactLocation& out) {
  if (Status st = check(q, r, first_link); st != Status::ok) return st;
  for (int l = first_link; l < dyn_.dof(); ++l) {
    prepare(q, r, l);
    locate_prepared(tried_[l]);
  }
  std::uint32_t within = 0;
  const int chosen = most_proximal_fit(
      first_link, [&](int l) { return tried_[l].found ? tried_[l].weighted_residual : -1.0; }, within);
  out = tried_[chosen];
  set_candidates(within, out);
  return Status::ok;
}

Status ContactLocalizer::update(In q, In r, int link, ContactLocation& out) {
  if (Status st = check(q, r, link); st != Status::ok) return st;
  remember(q, r);
  prepare(q, r, link);
  accumulate_prepared();
  answer_prepared(out);
  return Status::ok;
}

Status ContactLocalizer::update_from(In q, In r, int first_link, ContactLocation& out) {
  if (Status st = check(q, r, first_link); st != Status::ok) return st;
  remember(q, r);
  for (int l = first_link; l < dyn_.dof(); ++l) {
    prepare(q, r, l);
    accumulate_prepared();
  }
  // the links' best accumulated fits as RMS residuals per sample
  std::uint32_t within = 0;
  const int chosen = most_proximal_fit(
      first_link, [&](int l) { return samples_[l] > 0 ? std::sqrt(best_score(l) / weight_[l]) : -1.0; }, within);
  prepare(q, r, chosen);
  answer_prepared(out);
  set_candidates(within, out);
  return Status::ok;
}

}  // namespace safereflex
