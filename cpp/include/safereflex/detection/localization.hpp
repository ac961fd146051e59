// Contact localisation: where on the isolated link a single contact is, and with what force,
// from the momentum residual alone (../shared/PIPELINE.md §1; T-RO 2017 "identification";
// Manuelli & Tedrake, IROS 2016, for the temporal part).
//
// A single contact on link i (the body moved by joint i) at the point p (its link frame),
// pushing with the force F (world frame, no moment), gives tau_K = J_p(q)^T F, and the settled
// residual r ~ tau_K. With J_p's linear rows A(p)^T = J_{p,v} restricted to the joints 0..i,
//     e(p) = min_{F in C(p)} || r_{0..i} - A(p) F ||^2 + || r_{i+1..} ||^2,
// C(p) the friction cone at p: F pushes into the surface (F . n <= 0 for the outward normal n)
// within mu of -n. For every candidate point of the link's sampled surface (RobotModel::
// surface, sampled once when the model is built) the 3 x 3 problem is solved: the damped
// least-squares F, projected onto the cone when outside it (the Euclidean projection, then
// the optimal magnitude along it: a feasible F, so e is an upper bound of the cone-constrained
// minimum). The best candidates (`restarts` starts at least two spacings apart) are refined on
// the surface by Levenberg-Marquardt over the point (in the tangent plane, projected back onto
// the union of shapes after each step: closed form for primitives, the nearest triangle for a
// mesh) and F together; a step is kept only while the residual decreases.
//
// What the equations allow (i+1 equations; unknowns: F (3) and the point on the 2-D surface):
// for i+1 >= 5 one sample determines the point (generically); for the proximal links a whole
// family of points explains r, and the answer is flagged ambiguous. `update` accumulates the
// candidates' fits e(p) [N m^2] over the ticks of a persistent contact (an exponential
// forgetting factor, 1 = none): as the configuration changes, only the true point keeps
// fitting; this is the contact particle filter's log-likelihood (a fixed Gaussian residual
// noise) on a fixed grid of particles. Where one sample cannot fix the point but fixes the force
// (3 or 4 joints), the grid's answer is then refined over a window of stored samples (`window`,
// kept evenly spread over the contact: when it is full every other sample is dropped and the
// stride doubles): a compass search on the surface for the point whose summed friction-cone fit
// over the window is lowest, from the best (over the window) of the `restarts` best grid starts
// and the last call's answer: a bounded number of steps per call, the search continuing over the
// calls as the contact lasts. (With 3 joints each sample's least squares fits any point; only
// the cone, seen from changing configurations, tells points apart. With 1 or 2 the force is not
// determined either, so the window cannot judge a point.)
//
// Ambiguity: the second-best candidate farther than region_radius from the best (its fit
// residual and distance), and the conditioning of A(p) (weighted, with residual_noise) at the
// answer. One sample: ambiguous when fewer than 5 joints carry the contact, or the second
// region's grid score is below ambiguity_ratio x the best start's grid score + relative_floor
// ||r||. Over time (update): only the second-region test, on the accumulated scores
// (second_residual is then their RMS per sample).
//
// ContactLocalizer is a workspace: the constructor allocates (and throws ConfigError, a
// std::invalid_argument, for bad options; std::invalid_argument for a model of more than
// kMaxLocalizedJoints joints); localize(), update() and reset() are real-time safe: no allocation, no
// exception, no lock. The work is bounded: the link's candidates (a 3 x 3 solve each), plus
// restarts x refine_iterations x up to 6 damping tries, each a projection onto the union of S
// shapes (S projections and S^2 inside tests; a mesh costs O(triangles) per projection and per
// inside test: keep meshes coarse, or use primitives, on the real-time path); the *_from calls
// repeat it for every link tried. The window refinement (update on a link of 3 or 4 joints) adds
// a kinematics pass per stored sample and at most restarts + 1 + 12 x 8 evaluations of the
// window's fit, each (window + 1) 3 x 3 fits and one projection onto the union of shapes.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <vector>

#include "safereflex/dynamics/dynamics.hpp"
#include "safereflex/model/robot_model.hpp"
#include "safereflex/status.hpp"

namespace safereflex {

inline constexpr int kMaxRestarts = 16;
inline constexpr int kMaxLocalizedJoints = 32;  // ContactLocation::candidate_links is a 32-bit set
inline constexpr int kMaxWindow = 64;

struct LocalizationOptions {
  double friction_coefficient = 0.6;  // mu >= 0 of the friction cone (inf: a half-space)
  double region_radius = 0.05;        // [m] > 0: "another region" is farther than this
  double ambiguity_ratio = 2.0;       // >= 1, see the header
  double relative_floor = 0.02;       // >= 0, see the header
  double residual_floor = 0.02;       // >= 0: fits closer than this are equal (localize_from) [N m,
                                      // or sigmas with residual_noise]
  // (dof,) sigma_j > 0 [N m] of the residual without contact, or empty: then every fit weighs
  // joint j by 1 / sigma_j (least squares whitened: the maximum-likelihood point under Gaussian
  // noise) and the scores, residual_floor and relative_floor are in units of sigma.
  Eigen::VectorXd residual_noise;
  int refine_iterations = 60;         // >= 0, per start
  int restarts = 4;                   // in [1, kMaxRestarts]: refinements from the best starts
  double forgetting = 1.0;            // in (0, 1]: update()'s weight of the past per tick
  // update(): samples kept over a contact to refine an answer one sample cannot determine (3 or 4
  // joints carry it), 0 (off: the best accumulated candidate) or in [2, kMaxWindow]. One sample
  // per update / update_from call, spread over the calls since the reset (forgetting does not
  // apply: the window spans the whole contact).
  int window = 16;

  // Throws ConfigError naming the field and the value (n: the model's joints, for residual_noise).
  void validate(int n) const;
};

// One estimate. Point and normal in the link frame (URDF), everything else world frame.
struct ContactLocation {
  bool found = false;      // false: no candidate (link without collision geometry) or r = 0
  int link = -1;           // 0-based body index
  int candidate = -1;      // best candidate in model.surface(link) before refinement (the window
                           // refinement: the best start over the window, where the search began
                           // unless it continued from the last call's answer)
  Eigen::Vector3d point = Eigen::Vector3d::Zero();        // link frame [m]
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();       // outward, link frame
  Eigen::Vector3d point_world = Eigen::Vector3d::Zero();  // [m]
  Eigen::Vector3d force = Eigen::Vector3d::Zero();        // [N]
  double fit_residual = 0.0;     // ||r - J_p^T F|| over all joints [N m]
  double weighted_residual = 0.0;  // the same weighted by 1 / sigma (= fit_residual without residual_noise)
  double relative_residual = 0.0;  // fit_residual / ||r||
  double second_residual = 0.0;  // the best weighted fit farther than region_radius [N m or sigmas] (inf: none)
  double second_distance = 0.0;  // its distance from the answer [m]
  double condition = 0.0;        // of A(p) (3 columns; inf when fewer than 3 joints)
  bool ambiguous = true;
  // *_from only (else just `link` / false): bit l set for every link tried whose fit is within
  // residual_floor of the best (the answer is the most proximal of them), and whether there is
  // more than one: then the residual cannot tell those links apart
  std::uint32_t candidate_links = 0;
  bool link_ambiguous = false;
  int samples = 0;               // ticks accumulated (update), 1 for localize
};

class ContactLocalizer {
 public:
  using In = Eigen::Ref<const Eigen::VectorXd>;

  explicit ContactLocalizer(std::shared_ptr<const RobotModel> model, const LocalizationOptions& options = {});

  const RobotModel& model() const { return dyn_.model(); }
  const LocalizationOptions& options() const { return options_; }

  // --- real-time safe ---
  // One sample on the given link: q, r (dof()) and the link (0-based). wrong_size (checked
  // first): sizes, link out of range; not_finite: NaN/Inf in q or r. ok with out.found = false
  // when the link has no candidate point or r = 0.
  [[nodiscard]] Status localize(In q, In r, int link, ContactLocation& out);
  // The same on the best of the links first_link .. dof()-1: isolation (15) names the last
  // joint over its threshold, but a contact on a distal link can leave the distal joints below
  // theirs (a push through their axes). Each link is localised, and the answer is the most
  // proximal link whose fit residual is within residual_floor of the best one. The
  // work is that of localize() times the links tried.
  [[nodiscard]] Status localize_from(In q, In r, int first_link, ContactLocation& out);
  // update / update_from: the same, accumulating every candidate's fit e since the last reset()
  // (per link, with the forgetting factor): the answer is the best accumulated candidate (links
  // compared by the RMS accumulated residual of their best candidate), refined on the
  // current sample where one sample determines the point (5 or more joints carry it), over the
  // window where it fixes the force (3 or 4 joints).
  // Reset at each new contact.
  [[nodiscard]] Status update(In q, In r, int link, ContactLocation& out);
  [[nodiscard]] Status update_from(In q, In r, int first_link, ContactLocation& out);
  void reset();

 private:
  struct Fit {
    Eigen::Vector3d F;
    double cost;  // e over joints 0..link (the tail is added by the caller)
  };
  Status check(In q, In r, int link) const;
  void prepare(In q, In r, int link);                       // J, pose, r at the link frame origin
  using JRef = Eigen::Ref<const Eigen::Matrix<double, 6, Eigen::Dynamic>>;
  // On the sample (J at the link frame origin and r, both weighted): d, n world, from the origin
  Fit fit_at(const JRef& J, In r, const Eigen::Vector3d& d, const Eigen::Vector3d& n) const;
  Fit fit_at(const Eigen::Vector3d& d, const Eigen::Vector3d& n) const { return fit_at(J_, r_, d, n); }
  Eigen::Vector3d row(int j, const Eigen::Vector3d& d) const;  // row j of A(d)
  bool in_cone(const Eigen::Vector3d& F, const Eigen::Vector3d& n) const;
  void scan();                                              // every candidate's cost into cost_
  void refine(int candidate, Eigen::Vector3d& p, Eigen::Vector3d& nl, Fit& fit) const;
  void remember(In q, In r);                                // into the window (update)
  int prepare_window();                                     // the window's samples on link_: their count
  double window_cost(int count, const Eigen::Vector3d& p, const Eigen::Vector3d& nl) const;  // p, nl link frame
  void refine_window(int count, Eigen::Vector3d& p, Eigen::Vector3d& nl, double& cost, double h) const;
  enum class Refinement { none, sample, window };
  void finish(const double* score, Refinement how, ContactLocation& out);
  void locate_prepared(ContactLocation& out);
  void accumulate_prepared();
  void answer_prepared(ContactLocation& out);
  double best_score(int link) const;
  // The most proximal link from `first` whose fit is within residual_floor of the best (fit(l) < 0:
  // no fit); into `within` the bit of every link within it.
  template <class FitOf>
  int most_proximal_fit(int first, FitOf fit, std::uint32_t& within) const;
  static void set_candidates(std::uint32_t within, ContactLocation& out);

  LocalizationOptions options_;
  Dynamics dyn_;
  Eigen::Matrix<double, 6, Eigen::Dynamic> J_;  // at the link frame origin
  Eigen::Matrix3d R_;                            // link frame in the world
  Eigen::Vector3d o_;
  Eigen::VectorXd r_;       // r weighted (whiten_)
  Eigen::VectorXd whiten_;  // 1 / sigma_j, or ones
  int link_ = -1;
  double tail2_ = 0.0, r2_ = 0.0;          // weighted
  double raw_tail2_ = 0.0, raw_r2_ = 0.0;  // in N m^2
  Eigen::VectorXd cost_;              // this tick, per candidate of link_
  Eigen::VectorXd total_;             // accumulated, every link's candidates one after the other
  std::vector<int> offset_;           // link l's candidates start at offset_[l] in total_
  std::vector<double> weight_;        // per link: sum of the forgetting weights
  std::vector<int> samples_;          // per link: samples accumulated
  std::vector<ContactLocation> tried_;  // the *_from calls' per-link answers
  // the window (update): raw q and r of the stored samples, and the samples seen since the reset
  Eigen::MatrixXd win_q_, win_r_;
  int win_count_ = 0;
  bool win_current_stored_ = false;  // the last remember() stored its sample
  std::int64_t win_seen_ = 0, win_stride_ = 1;
  // the stored samples and the current one on link_ (prepare_window), weighted: J (6 x n each),
  // R (3 x 3 each), r, tail2
  Eigen::Matrix<double, 6, Eigen::Dynamic> win_J_;
  Eigen::Matrix<double, 3, Eigen::Dynamic> win_R_;
  Eigen::MatrixXd win_rw_;
  Eigen::VectorXd win_tail2_;
  // the window refinement's last answer (link frame), where the next call's search may continue
  Eigen::Vector3d warm_point_ = Eigen::Vector3d::Zero(), warm_normal_ = Eigen::Vector3d::Zero();
  int warm_link_ = -1;
};

}  // namespace safereflex
