// The operation-state machine of Fig. 1: every transition, table-driven, including re-entry into
// REFLEX, refused resume and reset, faults from every state, and the event log's capacity.
#include "safereflex/supervisor/supervisor.hpp"

#include <gtest/gtest.h>

#include <limits>
#include <optional>
#include <vector>

#include "alloc_guard.hpp"

namespace safereflex {
namespace {

using S = OperationState;
using C = EventCause;

constexpr double kRStop = 1.0, kQdStop = 0.01;

// Detection verdicts used in the table
Detection quiet() { return Detection{}; }  // nothing over, flag down, ||r|| = 0
Detection rising(int joint = 3) {
  Detection d;
  d.over = d.collision = d.rising = true;
  d.joint = d.isolated_link = joint;
  d.peak = d.r_norm = 9.0;
  return d;
}
Detection flag_up_over() { Detection d = rising(); d.rising = false; return d; }    // still in contact
Detection flag_up_under() { Detection d = flag_up_over(); d.over = false; d.r_norm = 2.0; return d; }  // fading
Detection flag_up_low() { Detection d = flag_up_under(); d.r_norm = 0.5 * kRStop; return d; }  // below r_stop, flag not yet released
Detection residual_low() { Detection d; d.r_norm = 0.5 * kRStop; return d; }

Supervisor make() {
  SupervisorConfig c;
  c.r_stop = kRStop;
  c.qd_stop = kQdStop;
  c.event_capacity = 64;
  return Supervisor(c, Eigen::VectorXd::Constant(7, 2.0 * kRStop));
}

// Bring a fresh supervisor into `state` along the paper's path.
void drive_to(Supervisor& s, S state) {
  std::int64_t t = 0;
  if (state == S::fault) { (void)s.step(t, Status::not_finite, quiet(), 0.0, Request::none); return; }
  if (state == S::normal) return;
  ASSERT_EQ(s.step(t++, Status::ok, rising(), 0.5, Request::none), S::reflex);
  if (state == S::reflex) return;
  ASSERT_EQ(s.step(t++, Status::ok, residual_low(), 0.5, Request::none), S::dissipation);
  if (state == S::dissipation) return;
  ASSERT_EQ(s.step(t++, Status::ok, quiet(), 0.5 * kQdStop, Request::none), S::stopped);
}

struct Row {
  const char* what;
  S from;
  Status input;
  Detection d;
  double qd;
  Request request;
  S to;
  std::optional<C> event;  // the event logged by this step, if any
};

TEST(Supervisor, EveryTransition) {
  const double moving = 0.5, still = 0.5 * kQdStop;
  const Row table[] = {
      // NORMAL
      {"normal, quiet: stays", S::normal, Status::ok, quiet(), moving, Request::none, S::normal, {}},
      {"normal, flag rises: reflex", S::normal, Status::ok, rising(), moving, Request::none, S::reflex, C::collision},
      {"normal, flag up (debounced elsewhere): reflex", S::normal, Status::ok, flag_up_over(), moving, Request::none, S::reflex, C::collision},
      {"normal, resume: refused", S::normal, Status::ok, quiet(), moving, Request::resume, S::normal, C::resume_refused},
      {"normal, reset: refused", S::normal, Status::ok, quiet(), moving, Request::reset, S::normal, C::reset_refused},
      {"normal, bad input: fault", S::normal, Status::not_finite, quiet(), moving, Request::none, S::fault, C::fault},
      // REFLEX
      {"reflex, contact goes on: stays", S::reflex, Status::ok, flag_up_over(), moving, Request::none, S::reflex, {}},
      {"reflex, residual fading above r_stop: stays", S::reflex, Status::ok, flag_up_under(), moving, Request::none, S::reflex, {}},
      {"reflex, new collision: stays, logged", S::reflex, Status::ok, rising(5), moving, Request::none, S::reflex, C::collision},
      {"reflex, ||r|| <= r_stop: dissipation", S::reflex, Status::ok, residual_low(), moving, Request::none, S::dissipation, C::residual_low},
      {"reflex, ||r|| <= r_stop with flag up: dissipation", S::reflex, Status::ok, flag_up_low(), moving, Request::none, S::dissipation, C::residual_low},
      {"reflex, slow but residual high: stays", S::reflex, Status::ok, flag_up_under(), still, Request::none, S::reflex, {}},
      {"reflex, resume: refused", S::reflex, Status::ok, flag_up_over(), moving, Request::resume, S::reflex, C::resume_refused},
      {"reflex, bad input: fault", S::reflex, Status::wrong_size, quiet(), moving, Request::none, S::fault, C::fault},
      // DISSIPATION
      {"dissipation, moving: stays", S::dissipation, Status::ok, quiet(), moving, Request::none, S::dissipation, {}},
      {"dissipation, flag up but under threshold: stays", S::dissipation, Status::ok, flag_up_low(), moving, Request::none, S::dissipation, {}},
      {"dissipation, renewed contact: reflex", S::dissipation, Status::ok, flag_up_over(), moving, Request::none, S::reflex, C::renewed_contact},
      {"dissipation, new collision: reflex", S::dissipation, Status::ok, rising(), moving, Request::none, S::reflex, C::renewed_contact},
      {"dissipation, stopped: stopped", S::dissipation, Status::ok, quiet(), still, Request::none, S::stopped, C::motion_stopped},
      {"dissipation, renewed contact while still: reflex first", S::dissipation, Status::ok, rising(), still, Request::none, S::reflex, C::renewed_contact},
      {"dissipation, bad input: fault", S::dissipation, Status::bad_time, quiet(), moving, Request::none, S::fault, C::fault},
      // STOPPED
      {"stopped, quiet: stays (no automatic restart)", S::stopped, Status::ok, quiet(), still, Request::none, S::stopped, {}},
      {"stopped, resume when quiet: normal", S::stopped, Status::ok, quiet(), still, Request::resume, S::normal, C::resume},
      {"stopped, resume while flag up: refused", S::stopped, Status::ok, flag_up_low(), still, Request::resume, S::stopped, C::resume_refused},
      {"stopped, resume while over (flag down): refused", S::stopped, Status::ok, [] { Detection d; d.over = true; return d; }(), still, Request::resume, S::stopped, C::resume_refused},
      {"stopped, pushed again: reflex", S::stopped, Status::ok, rising(), still, Request::none, S::reflex, C::renewed_contact},
      {"stopped, reset: refused", S::stopped, Status::ok, quiet(), still, Request::reset, S::stopped, C::reset_refused},
      {"stopped, bad input: fault", S::stopped, Status::not_finite, quiet(), still, Request::none, S::fault, C::fault},
      // FAULT
      {"fault, good input: stays until reset", S::fault, Status::ok, quiet(), still, Request::none, S::fault, {}},
      {"fault, still bad: stays, one event only", S::fault, Status::not_finite, quiet(), still, Request::none, S::fault, {}},
      {"fault, resume: refused", S::fault, Status::ok, quiet(), still, Request::resume, S::fault, C::resume_refused},
      {"fault, reset with bad input: refused", S::fault, Status::not_finite, quiet(), still, Request::reset, S::fault, C::reset_refused},
      {"fault, reset with good input: normal", S::fault, Status::ok, quiet(), still, Request::reset, S::normal, C::reset},
  };
  for (const Row& row : table) {
    SCOPED_TRACE(row.what);
    Supervisor s = make();
    drive_to(s, row.from);
    ASSERT_EQ(s.state(), row.from);
    Event e;
    while (s.events().pop(e)) {}
    EXPECT_EQ(s.step(100, row.input, row.d, row.qd, row.request), row.to);
    if (row.event) {
      ASSERT_TRUE(s.events().pop(e)) << "no event";
      EXPECT_EQ(e.cause, *row.event) << to_string(e.cause);
      EXPECT_EQ(e.from, row.from);
      EXPECT_EQ(e.to, row.to);
      EXPECT_EQ(e.tick, 100);
      if (row.input != Status::ok) EXPECT_EQ(e.status, row.input);
    }
    EXPECT_FALSE(s.events().pop(e)) << "unexpected event " << to_string(e.cause);
  }
}

TEST(Supervisor, EventCarriesTheIsolatedLinkAndPeak) {
  Supervisor s = make();
  (void)s.step(7, Status::ok, rising(4), 0.5, Request::none);
  Event e;
  ASSERT_TRUE(s.events().pop(e));
  EXPECT_EQ(e.joint, 4);
  EXPECT_EQ(e.isolated_link, 4);
  EXPECT_EQ(e.peak_residual, 9.0);
  EXPECT_EQ(e.tick, 7);
}

TEST(Supervisor, RejectsRStopAtOrAboveAThreshold) {
  SupervisorConfig c;
  c.r_stop = 2.0;
  EXPECT_THROW(Supervisor(c, Eigen::VectorXd::Constant(3, 2.0)), std::invalid_argument);
  c.r_stop = 0.0;
  EXPECT_THROW(Supervisor(c, Eigen::VectorXd::Constant(3, 2.0)), std::invalid_argument);
  c.r_stop = 1.0;
  c.qd_stop = -1.0;
  EXPECT_THROW(Supervisor(c, Eigen::VectorXd::Constant(3, 2.0)), std::invalid_argument);
}

TEST(Supervisor, RejectsRStopAtOrAboveTheNormThreshold) {
  // with r_norm_low < ||r|| <= r_stop, DISSIPATION would see a renewed contact and REFLEX an
  // ended one at every sample
  SupervisorConfig c;
  c.r_stop = 3.0;
  EXPECT_THROW(Supervisor(c, Eigen::VectorXd::Constant(3, 10.0), 2.0), std::invalid_argument);
  EXPECT_NO_THROW(Supervisor(c, Eigen::VectorXd::Constant(3, 10.0), 4.0));
}

TEST(Supervisor, EveryRefusedRequestIsLogged) {
  Event e;
  // resume with bad input: the fault, then the refusal
  Supervisor a = make();
  EXPECT_EQ(a.step(1, Status::not_finite, quiet(), 0.0, Request::resume), S::fault);
  ASSERT_TRUE(a.events().pop(e));
  EXPECT_EQ(e.cause, C::fault);
  ASSERT_TRUE(a.events().pop(e));
  EXPECT_EQ(e.cause, C::resume_refused);
  // resume while pushed in STOPPED: refused, then back to REFLEX
  Supervisor b = make();
  drive_to(b, S::stopped);
  while (b.events().pop(e)) {}
  EXPECT_EQ(b.step(9, Status::ok, rising(), 0.0, Request::resume), S::reflex);
  ASSERT_TRUE(b.events().pop(e));
  EXPECT_EQ(e.cause, C::resume_refused);
  ASSERT_TRUE(b.events().pop(e));
  EXPECT_EQ(e.cause, C::renewed_contact);
}

TEST(EventLog, FullLogCountsDroppedEventsAndKeepsTheOldest) {
  EventLog log(3);
  for (int k = 0; k < 5; ++k) log.push(Event{k});
  EXPECT_EQ(log.size(), 3u);
  EXPECT_EQ(log.dropped(), 2u);
  Event e;
  for (int k = 0; k < 3; ++k) {
    ASSERT_TRUE(log.pop(e));
    EXPECT_EQ(e.tick, k);
  }
  EXPECT_FALSE(log.pop(e));
  log.push(Event{9});  // wraps around the ring
  ASSERT_TRUE(log.pop(e));
  EXPECT_EQ(e.tick, 9);
}

TEST(Supervisor, StepAllocatesNothing) {
  Supervisor s = make();
  testing::AllocationGuard guard;
  for (int k = 0; k < 10000; ++k) {
    (void)s.step(k, Status::ok, k % 50 == 0 ? rising() : residual_low(), k % 7 == 0 ? 0.0 : 1.0,
                 k % 11 == 0 ? Request::resume : Request::none);
    Event e;
    while (s.events().pop(e)) {}
  }
  EXPECT_EQ(guard.count(), 0u);
}

}  // namespace
}  // namespace safereflex

// ---- GUIDED (an intended contact, control/guidance.hpp) ---------------------------------------

namespace safereflex {
namespace {

Supervisor make_guiding() {
  SupervisorConfig c;
  c.r_stop = kRStop;
  c.qd_stop = kQdStop;
  c.event_capacity = 64;
  return Supervisor(c, Eigen::VectorXd::Constant(7, 2.0 * kRStop), std::numeric_limits<double>::infinity(), true);
}
ContactVerdict verdict(ContactClass kind, bool over_level = false, bool impact = false) {
  return ContactVerdict{kind, over_level, impact};
}

// The path of a push: REFLEX while undecided, GUIDED once intended, NORMAL once the episode is over
// (not while a residual is still over); each step an event.
TEST(Supervisor, IntendedContactIsGuidedAndReleased) {
  Supervisor s = make_guiding();
  EXPECT_EQ(s.step(0, Status::ok, rising(), 0.1, Request::none, verdict(ContactClass::undecided)), S::reflex);
  EXPECT_EQ(s.step(1, Status::ok, flag_up_over(), 0.1, Request::none, verdict(ContactClass::undecided)), S::reflex);
  EXPECT_EQ(s.step(2, Status::ok, flag_up_over(), 0.1, Request::none, verdict(ContactClass::intended)), S::guided);
  // the flag dropping and rising again within the episode keeps GUIDED (the class stays)
  EXPECT_EQ(s.step(3, Status::ok, flag_up_under(), 0.1, Request::none, verdict(ContactClass::intended)), S::guided);
  EXPECT_EQ(s.step(4, Status::ok, rising(), 0.1, Request::none, verdict(ContactClass::intended)), S::guided);
  Detection over_no_flag = quiet();
  over_no_flag.over = true;
  EXPECT_EQ(s.step(5, Status::ok, over_no_flag, 0.1, Request::none, verdict(ContactClass::none)), S::guided);
  EXPECT_EQ(s.step(6, Status::ok, quiet(), 0.1, Request::none, verdict(ContactClass::none)), S::normal);
  std::vector<C> causes;
  Event e;
  while (s.events().pop(e)) causes.push_back(e.cause);
  EXPECT_EQ(causes, (std::vector<C>{C::collision, C::guided, C::released}));
}

// Out of GUIDED for the reflex: the collision level, an impact-like jump, a class no longer
// intended; and once escalated the same episode is not guided again.
TEST(Supervisor, GuidedEscalatesAndStaysEscalated) {
  for (const ContactVerdict& why : {verdict(ContactClass::intended, true), verdict(ContactClass::intended, false, true),
                                    verdict(ContactClass::collision)}) {
    Supervisor s = make_guiding();
    (void)s.step(0, Status::ok, rising(), 0.1, Request::none, verdict(ContactClass::undecided));
    ASSERT_EQ(s.step(1, Status::ok, flag_up_over(), 0.1, Request::none, verdict(ContactClass::intended)), S::guided);
    EXPECT_EQ(s.step(2, Status::ok, flag_up_over(), 0.1, Request::none, why), S::reflex);
    EXPECT_EQ(s.step(3, Status::ok, flag_up_over(), 0.1, Request::none, verdict(ContactClass::intended)), S::reflex);
    Event e;
    std::vector<C> causes;
    while (s.events().pop(e)) causes.push_back(e.cause);
    ASSERT_EQ(causes.size(), 3u);
    EXPECT_EQ(causes[2], why.over_collision_level ? C::collision_level : C::escalated);
  }
}

// Only the contact that left NORMAL can be guided: after a collision (decided so, or ended) a
// later intended contact gets the paper's reaction, and the arm waits for a resume.
TEST(Supervisor, NoGuidanceAfterACollision) {
  Supervisor s = make_guiding();
  (void)s.step(0, Status::ok, rising(), 0.1, Request::none, verdict(ContactClass::collision));
  EXPECT_EQ(s.step(1, Status::ok, residual_low(), 0.1, Request::none, verdict(ContactClass::collision)), S::dissipation);
  EXPECT_EQ(s.step(2, Status::ok, quiet(), 0.1, Request::none, verdict(ContactClass::none)), S::dissipation);
  // a push during the braking: intended, but not guided
  EXPECT_EQ(s.step(3, Status::ok, rising(), 0.1, Request::none, verdict(ContactClass::undecided)), S::reflex);
  EXPECT_EQ(s.step(4, Status::ok, flag_up_over(), 0.1, Request::none, verdict(ContactClass::intended)), S::reflex);
  // without guidance (the paper's machine) an intended contact is never guided
  Supervisor paper = make();
  (void)paper.step(0, Status::ok, rising(), 0.1, Request::none, verdict(ContactClass::undecided));
  EXPECT_EQ(paper.step(1, Status::ok, flag_up_over(), 0.1, Request::none, verdict(ContactClass::intended)), S::reflex);
}

}  // namespace
}  // namespace safereflex
