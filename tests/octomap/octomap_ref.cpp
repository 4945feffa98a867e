// The reference for uav-autonomy's occupancy map: OctoMap itself (Debian's liboctomap-dev), on the
// same PCD scans. Inserts them (insertPointCloud, discretize = false, the parameters of our map),
// times it, reports OctoMap's memory and lookup rate, and, given one of our .bt files, reads it with
// OctoMap's own reader and compares the classification of every voxel known to either map.
//
//   octomap_ref --res 0.1 --max-range 8 [--ours OURS.bt] [--out REF.bt] [--lookups N] SCAN.pcd...
//
// Prints `key=value` lines. Built by scripts/octomap-ref.sh; not part of the cargo workspace.
#include <octomap/octomap.h>
#include <valgrind/callgrind.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

struct Scan {
  octomap::point3d origin;
  octomap::Pointcloud points;  // world frame
};

// A binary PCD with float32 x y z first (what uav-autonomy's pcd::write produces), VIEWPOINT
// giving the sensor pose; points transformed to the world in double, then rounded to float, as
// our reader does.
static bool read_pcd(const std::string& path, Scan& scan) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  std::string line;
  double vp[7] = {0, 0, 0, 1, 0, 0, 0};
  size_t n = 0;
  bool binary = false;
  while (std::getline(in, line)) {
    std::istringstream words(line);
    std::string key;
    words >> key;
    if (key == "VIEWPOINT") {
      for (double& v : vp) words >> v;
    } else if (key == "POINTS") {
      words >> n;
    } else if (key == "DATA") {
      std::string kind;
      words >> kind;
      binary = kind == "binary";
      break;
    }
  }
  if (!binary) return false;
  const double tx = vp[0], ty = vp[1], tz = vp[2], w = vp[3], x = vp[4], y = vp[5], z = vp[6];
  const double r[3][3] = {
      {1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)},
      {2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)},
      {2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)},
  };
  scan.origin = octomap::point3d((float)tx, (float)ty, (float)tz);
  scan.points.reserve(n);
  std::vector<float> xyz(3 * n);
  in.read(reinterpret_cast<char*>(xyz.data()), (std::streamsize)(xyz.size() * sizeof(float)));
  if (!in) return false;
  for (size_t i = 0; i < n; ++i) {
    const double p[3] = {xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]};
    if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) continue;
    double q[3];
    for (int a = 0; a < 3; ++a) q[a] = r[a][0] * p[0] + r[a][1] * p[1] + r[a][2] * p[2];
    scan.points.push_back((float)(q[0] + tx), (float)(q[1] + ty), (float)(q[2] + tz));
  }
  return true;
}

// 0 unknown, 1 free, 2 occupied.
static int classify(const octomap::OcTree& t, const octomap::OcTreeKey& k) {
  const octomap::OcTreeNode* n = t.search(k);
  if (!n) return 0;
  return t.isNodeOccupied(n) ? 2 : 1;
}

int main(int argc, char** argv) {
  double res = 0.1, max_range = 8.0;
  std::string ours, out;
  size_t lookups = 1000000;
  std::vector<std::string> files;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) { std::cerr << a << " needs a value\n"; std::exit(2); }
      return argv[++i];
    };
    if (a == "--res") res = std::atof(next().c_str());
    else if (a == "--max-range") max_range = std::atof(next().c_str());
    else if (a == "--ours") ours = next();
    else if (a == "--out") out = next();
    else if (a == "--lookups") lookups = std::strtoul(next().c_str(), nullptr, 10);
    else files.push_back(a);
  }
  std::vector<Scan> scans(files.size());
  size_t points = 0;
  for (size_t i = 0; i < files.size(); ++i) {
    if (!read_pcd(files[i], scans[i])) { std::cerr << files[i] << ": not a binary x y z PCD\n"; return 1; }
    points += scans[i].points.size();
  }
  octomap::OcTree tree(res);
  tree.setProbHit(0.7);
  tree.setProbMiss(0.4);
  tree.setClampingThresMin(0.12);
  tree.setClampingThresMax(0.97);
  tree.setOccupancyThres(0.5);
  CALLGRIND_START_INSTRUMENTATION;
  auto t0 = std::chrono::steady_clock::now();
  for (auto& s : scans) tree.insertPointCloud(s.points, s.origin, max_range, false, false);
  auto t1 = std::chrono::steady_clock::now();
  CALLGRIND_STOP_INSTRUMENTATION;
  double secs = std::chrono::duration<double>(t1 - t0).count();
  std::printf("octomap_scans=%zu\noctomap_points=%zu\noctomap_insert_s=%.4f\noctomap_points_per_s=%.0f\n",
              scans.size(), points, secs, points / secs);
  std::printf("octomap_memory_bytes=%zu\noctomap_leaves=%zu\n", tree.memoryUsage(), tree.getNumLeafNodes());
  double x0, y0, z0, x1, y1, z1;
  tree.getMetricMin(x0, y0, z0);
  tree.getMetricMax(x1, y1, z1);
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<float> ux(x0, x1), uy(y0, y1), uz(z0, z1);
  std::vector<octomap::point3d> probes(lookups);
  for (auto& p : probes) p = octomap::point3d(ux(rng), uy(rng), uz(rng));
  size_t occupied = 0;
  auto l0 = std::chrono::steady_clock::now();
  for (auto& p : probes) {
    const octomap::OcTreeNode* n = tree.search(p);
    occupied += (n && tree.isNodeOccupied(n));
  }
  auto l1 = std::chrono::steady_clock::now();
  std::printf("octomap_lookups_per_s=%.0f\noctomap_lookup_occupied=%zu\n",
              lookups / std::chrono::duration<double>(l1 - l0).count(), occupied);
  if (!out.empty() && !tree.writeBinary(out)) { std::cerr << out << ": cannot write\n"; return 1; }
  if (ours.empty()) return 0;

  octomap::OcTree theirs(res);
  if (!theirs.readBinary(ours)) { std::cerr << ours << ": OctoMap cannot read it\n"; return 1; }
  std::printf("ours_read_by_octomap=1\nours_nodes=%zu\n", theirs.size());
  // Classification over every voxel known to either map (both expanded to single voxels).
  octomap::OcTree ref_full(tree), ours_full(theirs);
  ref_full.expand();
  ours_full.expand();
  size_t known = 0, agree = 0, only_ref = 0, only_ours = 0, flipped = 0;
  for (auto it = ref_full.begin_leafs(), end = ref_full.end_leafs(); it != end; ++it) {
    ++known;
    int a = ref_full.isNodeOccupied(*it) ? 2 : 1;
    int b = classify(ours_full, it.getKey());
    if (a == b) ++agree;
    else if (b == 0) ++only_ref;
    else ++flipped;
  }
  for (auto it = ours_full.begin_leafs(), end = ours_full.end_leafs(); it != end; ++it) {
    if (classify(ref_full, it.getKey()) == 0) { ++known; ++only_ours; }
  }
  std::printf("voxels_known_to_either=%zu\nvoxels_agreeing=%zu\nvoxels_only_octomap=%zu\nvoxels_only_ours=%zu\n"
              "voxels_flipped=%zu\nagreement=%.6f\n",
              known, agree, only_ref, only_ours, flipped, known ? (double)agree / known : 1.0);
  return 0;
}
