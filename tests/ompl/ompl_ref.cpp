// The reference for uav-autonomy's planner: OMPL's RRTstar (Debian's libompl-dev) on the same
// problems with the same validity model (a sphere against yawed boxes and the bounds as walls,
// motions checked every 5 cm). Reads the problem file plan-bench writes, plans every problem at
// every budget for one seed, raw (the whole budget searching) and simplified (80% searching, 20% in
// OMPL's PathSimplifier, the split our planner uses), and measures the validity checker's rate.
//
//   ompl_ref PROBLEMS.txt SEED
//
// PROBLEMS.txt: `bounds x0 y0 z0 x1 y1 z1`, `radius r`, `box cx cy cz hx hy hz yaw_rad`...,
// `problem sx sy sz gx gy gz tol`..., `budgets ms...`. Prints one line per run:
// `run problem budget_ms mode solved length_m checks`, then `checks_per_s N`.
// Built by scripts/plan-bench.sh; not part of the cargo workspace.
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/geometric/PathSimplifier.h>
#include <ompl/geometric/SimpleSetup.h>
#include <ompl/geometric/planners/rrt/RRTstar.h>
#include <ompl/util/Console.h>
#include <ompl/util/RandomNumbers.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

namespace ob = ompl::base;
namespace og = ompl::geometric;

struct Box {
  double c[3], h[3], cs, sn;  // centre, half extents, cos and sin of -yaw
};
struct Problem {
  double s[3], g[3], tol;
};

static double lo[3], hi[3], radius = 0.35;
static std::vector<Box> boxes;
static unsigned long long checks = 0;

static bool valid(double x, double y, double z) {
  ++checks;
  const double p[3] = {x, y, z};
  for (int i = 0; i < 3; ++i)
    if (p[i] - lo[i] < radius || hi[i] - p[i] < radius) return false;
  for (const Box& b : boxes) {
    const double dx = x - b.c[0], dy = y - b.c[1], dz = z - b.c[2];
    const double l[3] = {b.cs * dx - b.sn * dy, b.sn * dx + b.cs * dy, dz};
    double out = 0, in = -1e300;
    for (int i = 0; i < 3; ++i) {
      const double q = std::fabs(l[i]) - b.h[i];
      out += q > 0 ? q * q : 0;
      in = std::max(in, q);
    }
    const double d = std::sqrt(out) + std::min(in, 0.0);
    if (d < radius) return false;
  }
  return true;
}

int main(int argc, char** argv) {
  if (argc != 3) { std::cerr << "usage: ompl_ref PROBLEMS.txt SEED\n"; return 2; }
  ompl::msg::setLogLevel(ompl::msg::LOG_NONE);
  ompl::RNG::setSeed(std::strtoul(argv[2], nullptr, 10));
  std::ifstream in(argv[1]);
  std::vector<Problem> problems;
  std::vector<double> budgets;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream w(line);
    std::string k;
    w >> k;
    if (k == "bounds") { w >> lo[0] >> lo[1] >> lo[2] >> hi[0] >> hi[1] >> hi[2]; }
    else if (k == "radius") { w >> radius; }
    else if (k == "box") {
      Box b; double yaw;
      w >> b.c[0] >> b.c[1] >> b.c[2] >> b.h[0] >> b.h[1] >> b.h[2] >> yaw;
      b.cs = std::cos(yaw); b.sn = -std::sin(yaw);
      boxes.push_back(b);
    } else if (k == "problem") {
      Problem p;
      w >> p.s[0] >> p.s[1] >> p.s[2] >> p.g[0] >> p.g[1] >> p.g[2] >> p.tol;
      problems.push_back(p);
    } else if (k == "budgets") {
      double b; while (w >> b) budgets.push_back(b);
    }
  }
  auto space = std::make_shared<ob::RealVectorStateSpace>(3);
  ob::RealVectorBounds bounds(3);
  for (int i = 0; i < 3; ++i) { bounds.setLow(i, lo[i]); bounds.setHigh(i, hi[i]); }
  space->setBounds(bounds);
  for (size_t pi = 0; pi < problems.size(); ++pi) {
    for (double budget : budgets) {
      for (int mode = 0; mode < 2; ++mode) {  // 0 raw, 1 simplified
        og::SimpleSetup ss(space);
        ss.setStateValidityChecker([](const ob::State* s) {
          const auto* v = s->as<ob::RealVectorStateSpace::StateType>();
          return valid(v->values[0], v->values[1], v->values[2]);
        });
        ss.getSpaceInformation()->setStateValidityCheckingResolution(0.05 / space->getMaximumExtent());
        ob::ScopedState<> start(space), goal(space);
        for (int i = 0; i < 3; ++i) { start[i] = problems[pi].s[i]; goal[i] = problems[pi].g[i]; }
        ss.setStartAndGoalStates(start, goal, problems[pi].tol);
        ss.setPlanner(std::make_shared<og::RRTstar>(ss.getSpaceInformation()));
        checks = 0;
        const double search_s = budget / 1000.0 * (mode ? 0.8 : 1.0);
        ob::PlannerStatus st = ss.solve(search_s);
        const bool solved = st == ob::PlannerStatus::EXACT_SOLUTION;
        double length = INFINITY;
        if (solved) {
          og::PathGeometric path = ss.getSolutionPath();
          if (mode) {
            og::PathSimplifier ps(ss.getSpaceInformation());
            ps.simplify(path, budget / 1000.0 * 0.2);
          }
          length = path.length();
        }
        std::printf("run %zu %.0f %s %d %.6f %llu\n", pi, budget, mode ? "simplified" : "raw", solved ? 1 : 0, length, checks);
        std::fflush(stdout);
      }
    }
  }
  // The checker's rate on random states in the bounds.
  ompl::RNG rng;
  const int n = 2000000;
  checks = 0;
  int ok = 0;
  auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < n; ++i)
    ok += valid(rng.uniformReal(lo[0], hi[0]), rng.uniformReal(lo[1], hi[1]), rng.uniformReal(lo[2], hi[2]));
  double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("checks_per_s %.0f valid %d\n", n / s, ok);
  return 0;
}
