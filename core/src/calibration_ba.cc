#include <lps/calibration_ba.h>
#include <lps/hit_model.h>
#include <lps/model.h>
#include <lps/pipeline.h>
#include <lps/plugin_host.h>
#include <lps/timing.h>

#include <ceres/ceres.h>
#include <ceres/product_manifold.h>
#include <ceres/sphere_manifold.h>

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

#include <algorithm>
#include <chrono>
#include <limits>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <set>
#include <sstream>

namespace lps::calib {

const char* ToString(CalibrationStatus s) {
  switch (s) {
    case CalibrationStatus::kOk: return "OK";
    case CalibrationStatus::kInvalidInput: return "INVALID_INPUT";
    case CalibrationStatus::kGaugeNotFixed: return "GAUGE_NOT_FIXED";
    case CalibrationStatus::kInsufficientExcitation: return "INSUFFICIENT_EXCITATION";
    case CalibrationStatus::kNotConverged: return "NOT_CONVERGED";
    case CalibrationStatus::kModelMismatch: return "MODEL_MISMATCH";
    case CalibrationStatus::kCovarianceFailed: return "COVARIANCE_FAILED";
  }
  return "?";
}

bool CalibrationOptions::IsValid(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(loss_scale > 0)) return fail("loss_scale must be > 0");
  if (!(outlier_threshold > 0)) return fail("outlier_threshold must be > 0");
  if (!(rejected_revolution_fraction > 0 && rejected_revolution_fraction <= 1))
    return fail("rejected_revolution_fraction must be in (0, 1]");
  if (!(rejected_receiver_fraction > 0 && rejected_receiver_fraction <= 1))
    return fail("rejected_receiver_fraction must be in (0, 1]");
  if (!(max_outlier_fraction > 0 && max_outlier_fraction <= 1)) return fail("max_outlier_fraction must be in (0, 1]");
  if (!(max_chi2_per_dof > 1)) return fail("max_chi2_per_dof must be > 1");
  if (!(refit_tolerance_sigma > 0)) return fail("refit_tolerance_sigma must be > 0");
  if (max_twist_refits < twist_refits) return fail("max_twist_refits must be >= twist_refits");
  if (max_iterations < 1 || intermediate_iterations < 1) return fail("max_iterations and intermediate_iterations must be >= 1");
  if (twist_refits < 0 || twist_window < 1) return fail("twist_refits must be >= 0 and twist_window >= 1");
  if (twist_degree < 2 || twist_degree > 3) return fail("twist_degree must be 2 or 3");
  if (!(function_tolerance >= 0 && gradient_tolerance >= 0 && parameter_tolerance >= 0))
    return fail("tolerances must be >= 0");
  if (num_threads < 1) return fail("num_threads must be >= 1");
  if (!(min_eigen_ratio > 0 && min_eigen_ratio < 1)) return fail("min_eigen_ratio must be in (0, 1)");
  return true;
}

namespace {

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// Residuals of one receiver's two hits. Parameters: pose block (quaternion
// x y z w of C, then T), landmark (N), plane 1 (b', c) on the unit circle,
// plane 2 normal, plane 2 offset.
struct HitResidual {
  double theta[2];
  Mat3 R[2];  // Exp(-[w dt_m]x): the twist's rotation back to the block instant
  Vec3 vdt[2];
  double cos_az1, sin_az1, d1, inv_sigma;

  template <typename T>
  bool operator()(const T* pose, const T* L, const T* p1, const T* n2, const T* d2, T* res) const {
    using V3 = Eigen::Matrix<T, 3, 1>;
    const Eigen::Map<const Eigen::Quaternion<T>> q(pose);
    const Eigen::Map<const V3> t(pose + 4);
    const Eigen::Map<const V3> l(L);
    const T n1[3] = {T(-sin_az1) * p1[0], T(cos_az1) * p1[0], p1[1]};
    for (int m = 0; m < 2; ++m) {
      // P_b = C0^T Exp(-[w dt]x) (L - T0 - v dt).
      const V3 y = l - t - vdt[m].cast<T>();
      const V3 y2 = R[m].cast<T>() * y;
      const V3 pb = q.conjugate() * y2;
      // The hit angle continued beyond the fan's reach (lps/hit_model.h), so
      // that a start or a trial step near the edge of reach evaluates.
      const T th = m == 0 ? HitAngleExtended(n1, T(d1), pb.x(), pb.y(), pb.z())
                          : HitAngleExtended(n2, d2[0], pb.x(), pb.y(), pb.z());
      res[m] = WrapResidual(T(theta[m]) - th) * T(inv_sigma);
    }
    return true;
  }
};

struct PriorResidual {
  Vec3 mean, inv_sigma;
  template <typename T>
  bool operator()(const T* L, T* res) const {
    for (int k = 0; k < 3; ++k) res[k] = (L[k] - T(mean[k])) * T(inv_sigma[k]);
    return true;
  }
};

struct DistanceResidual {
  double distance, inv_sigma;
  template <typename T>
  bool operator()(const T* a, const T* b, T* res) const {
    using std::sqrt;
    const T dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
    res[0] = (sqrt(dx * dx + dy * dy + dz * dz) - T(distance)) * T(inv_sigma);
    return true;
  }
};

using PoseManifold = ceres::ProductManifold<ceres::EigenQuaternionManifold, ceres::EuclideanManifold<3>>;

// Parameter storage and one ceres::Problem over it.
struct Model {
  std::vector<std::array<double, 7>> poses;
  std::vector<BlockMotion> motion;  // per block, held in one adjustment
  std::map<int, std::array<double, 3>> L;  // by landmark id (every landmark seen or with a distance)
  double p1[2] = {0, 1}, n2[3] = {0, 0, 1}, d2 = 0;
  double cos_az1 = 1, sin_az1 = 0, d1 = 0;

  PoseManifold pose_manifold;
  ceres::SphereManifold<ceres::DYNAMIC> circle{2};  // the static size 2 does not compile in Ceres 2.1
  ceres::SphereManifold<3> sphere;
  std::unique_ptr<ceres::LossFunction> loss;
  std::unique_ptr<ceres::Problem> problem;
  std::vector<ceres::ResidualBlockId> hit_blocks;  // per input hit (nullptr when left out)
  std::vector<ceres::CostFunction*> hit_costs;

  Plane PlaneEstimate(int m) const {
    Plane p;
    if (m == 0) {
      p.n = Vec3(-sin_az1 * p1[0], cos_az1 * p1[0], p1[1]);
      p.d = d1;
    } else {
      p.n = Vec3(n2[0], n2[1], n2[2]);
      p.d = d2;
    }
    return p;
  }
};

struct Roles {
  std::set<int> held_fixed, prior, free_;  // landmark ids (seen in the recording, or with a prior)
  bool Estimated(int id) const { return prior.count(id) || free_.count(id); }
};

// Calibration parameter layout (tangent coordinates) for the information matrix.
struct Layout {
  std::vector<int> lm_ids;       // estimated landmarks, 3 each
  std::map<int, int> lm_offset;  // id -> offset
  int p1 = -1, n2 = -1, d2 = -1;  // plane offsets (tangent sizes 1, 2, 1) or -1
  int size = 0;
  std::string Name(int i) const {
    for (const auto& [id, o] : lm_offset)
      if (i >= o && i < o + 3) return "landmark " + std::to_string(id);
    if (i == p1) return "plane 1 tilt";
    if (i >= n2 && n2 >= 0 && i < n2 + 2) return "plane 2 normal";
    if (i == d2) return "plane 2 offset d";
    return "?";
  }
};

void BuildProblem(const CalibrationInput& in, const CalibrationOptions& opt, const Roles& roles,
                  const std::vector<char>& use_hit, Model* m) {
  ceres::Problem::Options po;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  m->problem = std::make_unique<ceres::Problem>(po);
  ceres::Problem& pr = *m->problem;
  m->loss.reset();
  if (opt.loss == CalibrationOptions::Loss::kHuber) m->loss = std::make_unique<ceres::HuberLoss>(opt.loss_scale);
  if (opt.loss == CalibrationOptions::Loss::kCauchy) m->loss = std::make_unique<ceres::CauchyLoss>(opt.loss_scale);
  m->hit_blocks.assign(in.hits.size(), nullptr);
  m->hit_costs.assign(in.hits.size(), nullptr);
  const double inv_sigma = 1.0 / in.calib.sigma;
  for (size_t i = 0; i < in.hits.size(); ++i) {
    if (!use_hit[i]) continue;
    const HitObservation& h = in.hits[i];
    const BlockMotion& mo = m->motion[h.block];
    auto* f = new HitResidual;
    for (int k = 0; k < 2; ++k) {
      const double t = h.dt[k], t2 = 0.5 * h.dt[k] * h.dt[k];
      f->theta[k] = h.theta[k];
      f->R[k] = so3::Exp(-(mo.twist.w * t + mo.ang_accel * t2));
      f->vdt[k] = mo.twist.v * t + mo.accel * t2;
    }
    f->cos_az1 = m->cos_az1;
    f->sin_az1 = m->sin_az1;
    f->d1 = m->d1;
    f->inv_sigma = inv_sigma;
    auto* cost = new ceres::AutoDiffCostFunction<HitResidual, 2, 7, 3, 2, 3, 1>(f);
    m->hit_costs[i] = cost;
    m->hit_blocks[i] = pr.AddResidualBlock(cost, m->loss.get(), m->poses[h.block].data(),
                                           m->L.at(h.receiver_id).data(), m->p1, m->n2, &m->d2);
  }
  for (auto& p : m->poses)
    if (pr.HasParameterBlock(p.data())) pr.SetManifold(p.data(), &m->pose_manifold);
  // The planes are in the problem when any hit is (the caller refuses to
  // solve one without hits).
  if (pr.HasParameterBlock(m->p1)) {
    pr.SetManifold(m->p1, &m->circle);
    pr.SetManifold(m->n2, &m->sphere);
  }
  if (!opt.estimate_planes && pr.HasParameterBlock(m->p1)) {
    pr.SetParameterBlockConstant(m->p1);
    pr.SetParameterBlockConstant(m->n2);
    pr.SetParameterBlockConstant(&m->d2);
  }
  for (auto& [id, l] : m->L) {
    if (!pr.HasParameterBlock(l.data())) pr.AddParameterBlock(l.data(), 3);
    if (!roles.Estimated(id)) pr.SetParameterBlockConstant(l.data());
  }
  for (int id : roles.prior) {
    const LandmarkSurvey& s = in.survey.at(id);
    auto* f = new PriorResidual{in.landmarks.Find(id)->p, s.sigma.cwiseInverse()};
    pr.AddResidualBlock(new ceres::AutoDiffCostFunction<PriorResidual, 3, 3>(f), nullptr, m->L.at(id).data());
  }
  for (const auto& d : in.distances) {
    auto* f = new DistanceResidual{d.distance, 1.0 / d.sigma};
    pr.AddResidualBlock(new ceres::AutoDiffCostFunction<DistanceResidual, 1, 3, 3>(f), nullptr,
                        m->L.at(d.id_a).data(), m->L.at(d.id_b).data());
  }
}

// Residuals (in sigma, unweighted) of every used hit at the current values.
void HitResiduals(const CalibrationInput& in, Model* m, std::vector<std::array<double, 2>>* r) {
  r->assign(in.hits.size(), {0, 0});
  for (size_t i = 0; i < in.hits.size(); ++i) {
    if (!m->hit_costs[i]) continue;
    const HitObservation& h = in.hits[i];
    const double* params[5] = {m->poses[h.block].data(), m->L.at(h.receiver_id).data(), m->p1, m->n2, &m->d2};
    m->hit_costs[i]->Evaluate(params, (*r)[i].data(), nullptr);
  }
}

ResidualStats Stats(const std::vector<std::array<double, 2>>& r, const std::vector<char>& use) {
  ResidualStats s;
  std::vector<double> a;
  double ss = 0;
  for (size_t i = 0; i < r.size(); ++i) {
    if (!use[i]) continue;
    for (double x : r[i]) {
      a.push_back(std::fabs(x));
      ss += x * x;
    }
  }
  s.hits = static_cast<int>(a.size());
  if (a.empty()) return s;
  std::sort(a.begin(), a.end());
  s.rms_sigma = std::sqrt(ss / a.size());
  s.median_abs_sigma = a[a.size() / 2];
  s.max_abs_sigma = a.back();
  return s;
}

// The information matrix of the calibration parameters with every pose block
// eliminated (Schur complement), in tangent coordinates, at the current
// values, hits weighted by the robust loss (IRLS weight). Also the smallest
// normalised eigenvalue of each pose block's own information.
Eigen::MatrixXd ReducedInformation(const CalibrationInput& in, const CalibrationOptions& opt, const Roles& roles,
                                   const Layout& lay, Model* m, std::vector<double>* pose_min_eig, bool robust) {
  const int n = lay.size;
  Eigen::MatrixXd S = Eigen::MatrixXd::Zero(n, n);
  const int nb = static_cast<int>(in.blocks.size());
  std::vector<Mat6> Hpp(nb, Mat6::Zero());
  std::vector<Eigen::MatrixXd> Hpc(nb, Eigen::MatrixXd::Zero(6, n)), Hcc(nb, Eigen::MatrixXd::Zero(n, n));
  Eigen::Matrix<double, 7, 6, Eigen::RowMajor> Pp;
  Eigen::Matrix<double, 2, 1> P1;
  Eigen::Matrix<double, 3, 2, Eigen::RowMajor> P2;
  m->circle.PlusJacobian(m->p1, P1.data());
  m->sphere.PlusJacobian(m->n2, P2.data());
  for (size_t i = 0; i < in.hits.size(); ++i) {
    if (!m->hit_costs[i]) continue;
    const HitObservation& h = in.hits[i];
    const double* params[5] = {m->poses[h.block].data(), m->L.at(h.receiver_id).data(), m->p1, m->n2, &m->d2};
    Eigen::Matrix<double, 2, 7, Eigen::RowMajor> Jq;
    Eigen::Matrix<double, 2, 3, Eigen::RowMajor> Jl, Jn2;
    Eigen::Matrix<double, 2, 2, Eigen::RowMajor> Jp1;
    Eigen::Matrix<double, 2, 1> Jd2;
    double* jac[5] = {Jq.data(), Jl.data(), Jp1.data(), Jn2.data(), Jd2.data()};
    double r[2];
    if (!m->hit_costs[i]->Evaluate(params, r, jac)) continue;
    m->pose_manifold.PlusJacobian(params[0], Pp.data());
    Eigen::Matrix<double, 2, 6> Jp = Jq * Pp;
    Eigen::MatrixXd Jc = Eigen::MatrixXd::Zero(2, n);
    if (lay.lm_offset.count(h.receiver_id)) Jc.middleCols<3>(lay.lm_offset.at(h.receiver_id)) = Jl;
    if (lay.p1 >= 0) {
      Jc.col(lay.p1) = Jp1 * P1;
      Jc.middleCols<2>(lay.n2) = Jn2 * P2;
      Jc.col(lay.d2) = Jd2;
    }
    double w = 1;
    if (m->loss && robust) {
      double rho[3];
      m->loss->Evaluate(r[0] * r[0] + r[1] * r[1], rho);
      w = rho[1];
    }
    // A hit at a singular point of the model (a receiver on the spin axis of
    // a wrong starting pose) is left out of the matrix rather than poisoning it.
    if (!Jp.allFinite() || !Jc.allFinite() || !std::isfinite(w)) continue;
    Hpp[h.block] += w * Jp.transpose() * Jp;
    Hpc[h.block] += w * Jp.transpose() * Jc;
    Hcc[h.block] += w * Jc.transpose() * Jc;
  }
  pose_min_eig->assign(nb, 0);
  for (int b = 0; b < nb; ++b) {
    const Eigen::VectorXd d = Hpp[b].diagonal().cwiseMax(1e-300).cwiseSqrt().cwiseInverse();
    const Mat6 Hn = d.asDiagonal() * Hpp[b] * d.asDiagonal();
    Eigen::SelfAdjointEigenSolver<Mat6> es(Hn);
    (*pose_min_eig)[b] = Hpp[b].diagonal().minCoeff() > 0 ? es.eigenvalues()(0) / es.eigenvalues()(5) : 0;
    // A block whose pose its hits do not determine contributes nothing.
    if ((*pose_min_eig)[b] > opt.min_eigen_ratio) S += Hcc[b] - Hpc[b].transpose() * Hpp[b].ldlt().solve(Hpc[b]);
  }
  for (int id : roles.prior) {
    const Vec3 is = in.survey.at(id).sigma.cwiseInverse();
    const int o = lay.lm_offset.at(id);
    for (int k = 0; k < 3; ++k) S(o + k, o + k) += is[k] * is[k];
  }
  for (const auto& d : in.distances) {
    const Vec3 a(m->L.at(d.id_a).data()), b(m->L.at(d.id_b).data());
    const Vec3 u = (a - b).normalized() / d.sigma;
    Eigen::VectorXd j = Eigen::VectorXd::Zero(n);
    if (lay.lm_offset.count(d.id_a)) j.segment<3>(lay.lm_offset.at(d.id_a)) = u;
    if (lay.lm_offset.count(d.id_b)) j.segment<3>(lay.lm_offset.at(d.id_b)) -= u;
    S += j * j.transpose();
  }
  return 0.5 * (S + S.transpose());
}

std::string Fmt(const char* f, double a) {
  char b[64];
  std::snprintf(b, sizeof b, f, a);
  return b;
}

std::string Ids(const std::set<int>& s) {
  std::string r;
  for (int i : s) r += (r.empty() ? "" : ", ") + std::to_string(i);
  return r.empty() ? "none" : r;
}

// Why the reduced information matrix is singular: the parameters in its
// null directions, and what the recording lacks.
std::string DescribeDegeneracy(const CalibrationInput& in, const Layout& lay, const Eigen::MatrixXd& S,
                               const Eigen::VectorXd& dinv, const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>& es,
                               double threshold, const Model& m) {
  std::ostringstream os;
  const Eigen::VectorXd ev = es.eigenvalues();
  const double top = ev(ev.size() - 1);
  int rank = 0;
  for (int i = 0; i < ev.size(); ++i) rank += ev(i) > threshold * top;
  os << "the recording does not determine the calibration: reduced information matrix of rank " << rank << " of "
     << S.rows() << " (smallest eigenvalue ratio " << Fmt("%.2g", std::max(0.0, ev(0) / top)) << "); not determined:";
  for (int i = 0; i < ev.size() && ev(i) <= threshold * top; ++i) {
    const Eigen::VectorXd u = (dinv.asDiagonal() * es.eigenvectors().col(i)).normalized();
    std::vector<std::pair<double, std::string>> parts;
    for (const auto& [id, o] : lay.lm_offset) {
      const Vec3 s = u.segment<3>(o);
      if (s.squaredNorm() > 0.05) {
        const Vec3 d = s.normalized();
        parts.push_back({s.squaredNorm(), "landmark " + std::to_string(id) + " along (" + Fmt("%.2f", d.x()) + ", " +
                                              Fmt("%.2f", d.y()) + ", " + Fmt("%.2f", d.z()) + ")"});
      }
    }
    if (lay.p1 >= 0) {
      if (u(lay.p1) * u(lay.p1) > 0.05) parts.push_back({u(lay.p1) * u(lay.p1), "plane 1 tilt"});
      const double s2 = u.segment<2>(lay.n2).squaredNorm();
      if (s2 > 0.05) parts.push_back({s2, "plane 2 normal"});
      if (u(lay.d2) * u(lay.d2) > 0.05) parts.push_back({u(lay.d2) * u(lay.d2), "plane 2 offset d"});
    }
    std::sort(parts.rbegin(), parts.rend());
    os << (i ? ";" : "") << " [";
    for (size_t k = 0; k < parts.size(); ++k) os << (k ? " with " : "") << parts[k].second;
    os << "]";
  }
  // The path's excitation: spread of the pose blocks' positions and orientations.
  double pos_spread = 0, rot_spread = 0, tilt_spread = 0;
  for (size_t a = 0; a < m.poses.size(); ++a) {
    const Eigen::Quaterniond qa(m.poses[a][3], m.poses[a][0], m.poses[a][1], m.poses[a][2]);
    const Vec3 ta(m.poses[a][4], m.poses[a][5], m.poses[a][6]);
    const Eigen::Quaterniond q0(m.poses[0][3], m.poses[0][0], m.poses[0][1], m.poses[0][2]);
    const Vec3 t0(m.poses[0][4], m.poses[0][5], m.poses[0][6]);
    pos_spread = std::max(pos_spread, (ta - t0).norm());
    rot_spread = std::max(rot_spread, qa.angularDistance(q0));
    tilt_spread = std::max(tilt_spread, std::acos(std::clamp((qa * Vec3::UnitZ()).dot(q0 * Vec3::UnitZ()), -1.0, 1.0)));
  }
  os << ". The recording has " << m.poses.size() << " pose block" << (m.poses.size() == 1 ? "" : "s")
     << ", positions within " << Fmt("%.3f", pos_spread) << " m of the first, orientations within "
     << Fmt("%.2f", rot_spread / kDeg) << " deg (spin axis within " << Fmt("%.2f", tilt_spread / kDeg) << " deg)";
  std::vector<std::string> missing;
  if (pos_spread < 0.1)
    missing.push_back(
        "translation: the transmitter stayed at one position, so each receiver's distance along its line of sight is "
        "not measured; record at several positions metres apart across the volume");
  if (rot_spread < 5 * kDeg)
    missing.push_back("rotation: the transmitter never turned; turn it (yaw, and tilt if the planes are estimated)");
  if (in.blocks.size() < 3) missing.push_back("stations: fewer than 3 pose blocks");
  if (!missing.empty()) {
    os << ". Missing excitation: ";
    for (size_t k = 0; k < missing.size(); ++k) os << (k ? "; " : "") << missing[k];
  }
  return os.str();
}

}  // namespace

CalibrationResult Calibrate(const CalibrationInput& in, const CalibrationOptions& opt) {
  const auto t_start = Clock::now();
  CalibrationResult res;
  auto fail = [&](CalibrationStatus s, const std::string& msg) {
    res.status = s;
    res.message = msg;
    res.total_seconds = Since(t_start);
    return res;
  };
  auto progress = [&](const std::string& s) {
    if (opt.progress) opt.progress(s);
  };
  std::string why;
  if (!opt.IsValid(&why)) return fail(CalibrationStatus::kInvalidInput, "options: " + why);
  const std::string src = in.source.empty() ? std::string("recording") : in.source;
  if (in.blocks.empty() || in.hits.empty()) return fail(CalibrationStatus::kInvalidInput, src + ": no hits to calibrate from");
  if (!(in.calib.sigma > 0)) return fail(CalibrationStatus::kInvalidInput, "transmitter sigma must be > 0");

  // Roles of the landmarks, and hits per landmark.
  std::map<int, int> hits_of;
  for (const auto& h : in.hits) {
    if (h.block < 0 || h.block >= static_cast<int>(in.blocks.size()))
      return fail(CalibrationStatus::kInvalidInput, src + ": hit with pose block " + std::to_string(h.block) + " out of range");
    if (!in.landmarks.Find(h.receiver_id))
      return fail(CalibrationStatus::kInvalidInput,
                  src + ": receiver " + std::to_string(h.receiver_id) + " is not in the configuration's landmarks");
    hits_of[h.receiver_id]++;
  }
  Roles roles;
  for (const auto& l : in.landmarks.all()) {
    auto it = in.survey.find(l.id);
    const bool approx = it != in.survey.end() && it->second.kind == LandmarkSurvey::Kind::kApproximate;
    const bool seen = hits_of.count(l.id) > 0;
    if (!approx) {
      if (seen) roles.held_fixed.insert(l.id);
    } else if (it->second.has_sigma) {
      roles.prior.insert(l.id);
    } else if (seen) {
      roles.free_.insert(l.id);
    } else {
      return fail(CalibrationStatus::kInsufficientExcitation,
                  "landmark " + std::to_string(l.id) + " is approximate without a sigma and has no hits in " + src +
                      ": nothing determines it (give it a sigma_mm, survey: fixed, or record it)");
    }
  }
  for (const auto& d : in.distances) {
    for (int id : {d.id_a, d.id_b})
      if (!in.landmarks.Find(id))
        return fail(CalibrationStatus::kInvalidInput, "distance: landmark " + std::to_string(id) + " is not in the configuration");
    if (!(d.distance > 0 && d.sigma > 0) || d.id_a == d.id_b)
      return fail(CalibrationStatus::kInvalidInput, "distance: needs two different landmarks, a distance > 0 and a sigma > 0");
  }
  if (roles.prior.empty() && roles.free_.empty() && !opt.estimate_planes)
    return fail(CalibrationStatus::kInvalidInput,
                "nothing to estimate: every landmark seen is fixed (mark some survey: approximate, or --hold) and "
                "the planes are not estimated (--planes)");
  // Gauge: landmarks held as surveyed (fixed, or with a stated sigma) that the recording sees.
  std::set<int> held = roles.held_fixed;
  for (int id : roles.prior)
    if (hits_of.count(id)) held.insert(id);
  if (held.size() < 3) {
    std::string msg = "gauge not fixed: " + std::to_string(held.size()) +
                      " landmark(s) seen in the recording are held as surveyed (" + Ids(held) +
                      "); the frame (3 translations, 3 rotations) and the scale need at least 3 non-collinear "
                      "landmarks held: mark them survey: fixed, or survey: approximate with sigma_mm, or name them "
                      "with --hold";
    if (held.size() == 2 && !in.distances.empty())
      msg += ". 2 held landmarks and a known distance fix the translation, the scale and two rotations, but not the "
             "rotation about the line through the two landmarks: hold a third";
    return fail(CalibrationStatus::kGaugeNotFixed, msg);
  }
  {
    Eigen::MatrixXd X(held.size(), 3);
    int k = 0;
    for (int id : held) X.row(k++) = in.landmarks.Find(id)->p.transpose();
    X.rowwise() -= X.colwise().mean();
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(X);
    const auto s = svd.singularValues();
    if (!(s(1) > 0.01 * s(0)))
      return fail(CalibrationStatus::kGaugeNotFixed,
                  "gauge not fixed: the landmarks held as surveyed (" + Ids(held) +
                      ") are (nearly) collinear, so the rotation about their line is not fixed: hold a landmark off "
                      "that line");
  }

  // Parameters at their starting values.
  Model m;
  m.poses.resize(in.blocks.size());
  for (const auto& b : in.blocks) m.motion.push_back({b.twist, b.accel, b.ang_accel});
  for (size_t b = 0; b < in.blocks.size(); ++b) {
    const Eigen::Quaterniond q = in.blocks[b].pose.Quaternion();
    m.poses[b] = {q.x(), q.y(), q.z(), q.w(), in.blocks[b].pose.T.x(), in.blocks[b].pose.T.y(), in.blocks[b].pose.T.z()};
  }
  for (const auto& l : in.landmarks.all())
    if (hits_of.count(l.id) || roles.prior.count(l.id)) m.L[l.id] = {l.p.x(), l.p.y(), l.p.z()};
  for (const auto& d : in.distances)
    for (int id : {d.id_a, d.id_b})
      if (!m.L.count(id)) {
        const Vec3 p = in.landmarks.Find(id)->p;
        m.L[id] = {p.x(), p.y(), p.z()};
      }
  {
    const Plane& a = in.calib.planes[0];
    const double bp = std::hypot(a.n.x(), a.n.y());
    if (!(bp > 1e-3)) return fail(CalibrationStatus::kInvalidInput, "plane 1 is (nearly) perpendicular to the spin axis");
    m.cos_az1 = a.n.y() / bp;
    m.sin_az1 = -a.n.x() / bp;
    m.p1[0] = bp;
    m.p1[1] = a.n.z();
    m.d1 = a.d;
    const Plane& b = in.calib.planes[1];
    m.n2[0] = b.n.x();
    m.n2[1] = b.n.y();
    m.n2[2] = b.n.z();
    m.d2 = b.d;
  }
  Layout lay;
  for (const auto& [id, l] : m.L)
    if (roles.Estimated(id)) {
      lay.lm_offset[id] = lay.size;
      lay.lm_ids.push_back(id);
      lay.size += 3;
    }
  if (opt.estimate_planes) {
    lay.p1 = lay.size;
    lay.n2 = lay.size + 1;
    lay.d2 = lay.size + 3;
    lay.size += 4;
  }
  res.calibration_dof = lay.size;
  res.revolutions = static_cast<int>(in.revolutions.size());
  res.blocks = static_cast<int>(in.blocks.size());

  std::vector<char> use(in.hits.size(), 1);
  BuildProblem(in, opt, roles, use, &m);
  std::vector<std::array<double, 2>> r;
  HitResiduals(in, &m, &r);
  res.initial = Stats(r, use);
  progress("calibrating from " + std::to_string(in.revolutions.size()) + " revolutions, " +
           std::to_string(in.blocks.size()) + " pose blocks, " + std::to_string(in.hits.size()) + " receiver hits; " +
           std::to_string(lay.lm_ids.size()) + " landmarks estimated (held: " + Ids(held) + ")" +
           (opt.estimate_planes ? ", planes estimated" : "") + "; start: residual RMS " +
           Fmt("%.2f", res.initial.rms_sigma) + " sigma");

  // Excitation, at the starting values: every pose block and the calibration
  // parameters (pose blocks eliminated) must be determined.
  bool after_solve = false;  // then a pose block gone undetermined only drops out of the reduced matrix
  auto check_excitation = [&](CalibrationResult* out) -> bool {
    std::vector<double> pose_eig;
    // At the start the residuals are those of the wrong calibration: the
    // geometry is checked with unit weights; at the solution, with the loss's.
    const Eigen::MatrixXd S = ReducedInformation(in, opt, roles, lay, &m, &pose_eig, after_solve);
    std::vector<char> has_hits(in.blocks.size(), 0);
    for (size_t i = 0; i < in.hits.size(); ++i)
      if (m.hit_costs[i]) has_hits[in.hits[i].block] = 1;
    for (size_t b = 0; b < pose_eig.size() && !after_solve; ++b) {
      if (!has_hits[b]) continue;  // every hit left out: not in the adjustment
      if (!(pose_eig[b] > opt.min_eigen_ratio)) {
        std::set<int> rx;
        for (const auto& h : in.hits)
          if (h.block == static_cast<int>(b)) rx.insert(h.receiver_id);
        const auto& rv = in.revolutions[in.blocks[b].first_revolution];
        out->status = CalibrationStatus::kInsufficientExcitation;
        out->message = "pose block " + std::to_string(b) + " (from sweep " + std::to_string(rv.sweep) + ", " + src +
                       ":" + std::to_string(rv.line) + ") is not determined by its hits (receivers " + Ids(rx) +
                       "): each pose needs at least 3 receivers in general position";
        return false;
      }
    }
    if (lay.size == 0) return true;
    const Eigen::VectorXd dinv = S.diagonal().cwiseMax(1e-300).cwiseSqrt().cwiseInverse();
    const Eigen::MatrixXd Sn = dinv.asDiagonal() * S * dinv.asDiagonal();
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(Sn);
    const Eigen::VectorXd ev = es.eigenvalues();
    out->min_eigen_ratio = std::max(0.0, ev(0) / ev(ev.size() - 1));
    out->rank = 0;
    for (int i = 0; i < ev.size(); ++i) out->rank += ev(i) > opt.min_eigen_ratio * ev(ev.size() - 1);
    for (int i = 0; i < S.rows(); ++i)
      if (!(S(i, i) > 0)) {
        out->status = CalibrationStatus::kInsufficientExcitation;
        out->message = lay.Name(i) + " is not constrained by any hit left in the adjustment of " + src +
                       " (no hits, or all of them in revolutions left out as undetermined or outliers)";
        return false;
      }
    if (out->rank < ev.size()) {
      out->status = CalibrationStatus::kInsufficientExcitation;
      out->message = DescribeDegeneracy(in, lay, S, dinv, es, opt.min_eigen_ratio, m);
      return false;
    }
    return true;
  };
  {
    // Pose blocks their own hits do not determine (a critical configuration
    // of the receivers, a wrong starting pose) are left out and reported.
    std::vector<double> pose_eig;
    ReducedInformation(in, opt, roles, lay, &m, &pose_eig, false);
    int dropped = 0;
    for (size_t i = 0; i < in.hits.size(); ++i)
      if (!(pose_eig[in.hits[i].block] > opt.min_eigen_ratio)) {
        use[i] = 0;
        ++dropped;
      }
    for (size_t b = 0; b < in.blocks.size(); ++b)
      if (!(pose_eig[b] > opt.min_eigen_ratio))
        for (int k = 0; k < in.blocks[b].revolutions; ++k)
          res.undetermined_revolutions.push_back(in.revolutions[in.blocks[b].first_revolution + k].sweep);
    if (2 * res.undetermined_revolutions.size() > in.revolutions.size())
      return fail(CalibrationStatus::kInsufficientExcitation,
                  std::to_string(res.undetermined_revolutions.size()) + " of " + std::to_string(in.revolutions.size()) +
                      " revolutions are at poses their hits do not determine (fewer than 3 receivers in general "
                      "position): record where more receivers are seen from different directions");
    if (dropped > 0) {
      progress(std::to_string(res.undetermined_revolutions.size()) +
               " revolutions left out: their poses are not determined by their hits");
      BuildProblem(in, opt, roles, use, &m);
    }
  }
  if (!check_excitation(&res)) {
    res.total_seconds = Since(t_start);
    return res;
  }

  ceres::Solver::Options so;
  switch (opt.linear_solver) {
    case CalibrationOptions::LinearSolver::kSparseSchur: so.linear_solver_type = ceres::SPARSE_SCHUR; break;
    case CalibrationOptions::LinearSolver::kIterativeSchur:
      so.linear_solver_type = ceres::ITERATIVE_SCHUR;
      so.preconditioner_type = ceres::SCHUR_JACOBI;
      break;
    case CalibrationOptions::LinearSolver::kDenseSchur: so.linear_solver_type = ceres::DENSE_SCHUR; break;
  }
  so.max_num_iterations = opt.max_iterations;
  so.function_tolerance = opt.function_tolerance;
  so.gradient_tolerance = opt.gradient_tolerance;
  so.parameter_tolerance = opt.parameter_tolerance;
  so.num_threads = opt.num_threads;
  so.logging_type = ceres::SILENT;
  struct Progress : ceres::IterationCallback {
    const std::function<void(const std::string&)>* cb;
    int pass;
    ceres::CallbackReturnType operator()(const ceres::IterationSummary& s) override {
      if (*cb && s.iteration > 0 && (s.iteration % 5 == 0 || s.iteration < 5)) {
        char b[160];
        std::snprintf(b, sizeof b, "  pass %d iteration %d: cost %.6g, |step| %.3g, %.2f s", pass, s.iteration, s.cost,
                      s.step_norm, s.cumulative_time_in_seconds);
        (*cb)(b);
      }
      return ceres::SOLVER_CONTINUE;
    }
  } cb;
  cb.cb = &opt.progress;
  so.callbacks.push_back(&cb);

  ceres::Solver::Summary summary;
  const auto t_solve = Clock::now();
  int pass = 0;
  // How far a pass moved the calibration parameters, in the tangent
  // coordinates of Layout (the motion refits are a fixed-point iteration: it
  // must settle before the result is used).
  struct Params {
    std::map<int, Vec3> L;
    double p1[2], n2[3], d2;
  };
  auto snapshot = [&]() {
    Params p;
    for (int id : lay.lm_ids) p.L[id] = Vec3(m.L.at(id).data());
    std::copy(m.p1, m.p1 + 2, p.p1);
    std::copy(m.n2, m.n2 + 3, p.n2);
    p.d2 = m.d2;
    return p;
  };
  Eigen::VectorXd delta = Eigen::VectorXd::Zero(lay.size);  // of the last pass
  auto tangent_delta = [&](const Params& before, const Params& after) {
    Eigen::VectorXd d = Eigen::VectorXd::Zero(lay.size);
    for (const auto& [id, o] : lay.lm_offset) d.segment<3>(o) = after.L.at(id) - before.L.at(id);
    if (lay.p1 >= 0) {
      m.circle.Minus(after.p1, before.p1, &d(lay.p1));
      m.sphere.Minus(after.n2, before.n2, &d(lay.n2));
      d(lay.d2) = after.d2 - before.d2;
    }
    return d;
  };
  auto solve = [&](const std::string& what, bool last) {
    cb.pass = ++pass;
    so.max_num_iterations = last ? opt.max_iterations : std::min(opt.max_iterations, opt.intermediate_iterations);
    const Params before = snapshot();
    ceres::Solve(so, m.problem.get(), &summary);
    res.iterations += static_cast<int>(summary.iterations.size());
    const Params after = snapshot();
    delta = tangent_delta(before, after);
    double dl_max = 0, dn_max = 0;
    int dl_id = 0;
    for (const auto& [id, o] : lay.lm_offset)
      if (delta.segment<3>(o).norm() > dl_max) dl_max = delta.segment<3>(o).norm(), dl_id = id;
    if (lay.p1 >= 0) dn_max = std::max(std::fabs(delta(lay.p1)), delta.segment<2>(lay.n2).norm());
    HitResiduals(in, &m, &r);
    const ResidualStats st = Stats(r, use);
    std::string mv = lay.lm_ids.empty() ? "" : "; landmarks moved <= " + Fmt("%.4f", 1e3 * dl_max) + " mm (" +
                                                   std::to_string(dl_id) + ")";
    if (lay.p1 >= 0)
      mv += ", normals <= " + Fmt("%.2f", dn_max / kArcsec) + " arcsec, d <= " +
            Fmt("%.4f", 1e3 * std::fabs(delta(lay.d2))) + " mm";
    progress("pass " + std::to_string(pass) + " (" + what + "): residual RMS " + Fmt("%.3f", st.rms_sigma) +
             " sigma" + mv + "; " + summary.BriefReport());
  };
  bool moving = false;
  for (const auto& b : in.blocks) moving |= b.revolutions == 1 && in.blocks.size() > 1;
  const int refits = moving ? opt.twist_refits : 0;
  solve("starting motion", refits == 0 && !opt.two_pass);
  // The refits run at least twist_refits times, then until settled: the
  // moves of the last two, z = |delta| in the metric of the calibration's
  // information (poses eliminated; z = 1: one sigma along the direction it
  // moved, the most any one parameter can have moved in its own sigma), fall
  // geometrically; what is still to go, z_last * rate / (1 - rate), must be
  // below refit_tolerance_sigma. At most max_twist_refits.
  double z_prev = -1;
  const int max_refits = refits == 0 ? 0 : std::max(refits, opt.max_twist_refits);  // twist_refits 0: none
  for (int k = 0; k < max_refits && summary.IsSolutionUsable(); ++k) {
    std::vector<Pose> poses(in.blocks.size());
    std::vector<double> ts(in.blocks.size());
    for (size_t b = 0; b < in.blocks.size(); ++b) {
      const auto& p = m.poses[b];
      poses[b] = Pose::FromQuaternion(Eigen::Quaterniond(p[3], p[0], p[1], p[2]), Vec3(p[4], p[5], p[6]));
      ts[b] = in.blocks[b].t_s;
    }
    for (size_t b = 0; b < in.blocks.size(); ++b)
      m.motion[b] = FitMotion(poses, ts, static_cast<int>(b), opt.twist_window, 1.0, opt.twist_degree);
    BuildProblem(in, opt, roles, use, &m);
    solve("motion refitted from the adjusted poses", false);
    if (lay.size == 0) {
      if (k + 1 >= refits) break;
      continue;
    }
    std::vector<double> unused;
    const Eigen::MatrixXd S = ReducedInformation(in, opt, roles, lay, &m, &unused, true);
    const double z = std::sqrt(std::max(0.0, delta.dot(S * delta)));
    res.refit_count = k + 1;
    if (z_prev >= 0) {
      const double rate = z_prev > 0 ? z / z_prev : 0;
      res.refit_rate = rate;
      res.refit_to_go_sigma = rate < 1 ? z * rate / (1 - rate) : std::numeric_limits<double>::infinity();
      res.refit_last_sigma = z;
      progress("  refit " + std::to_string(k + 1) + " moved the calibration " + Fmt("%.3f", z) + " sigma, " +
               Fmt("%.2f", rate) + " x the refit before: about " +
               (std::isfinite(res.refit_to_go_sigma) ? Fmt("%.2f", res.refit_to_go_sigma) : std::string("unbounded")) +
               " sigma still to go");
      if (k + 1 >= refits && res.refit_to_go_sigma <= opt.refit_tolerance_sigma) break;
    }
    z_prev = z;
  }
  if (!opt.two_pass && pass > 1) solve("final", true);
  if (opt.two_pass && summary.IsSolutionUsable()) {
    // Leave out the outlier hits and solve again.
    int dropped = 0;
    for (size_t i = 0; i < in.hits.size(); ++i)
      if (std::max(std::fabs(r[i][0]), std::fabs(r[i][1])) > opt.outlier_threshold) {
        use[i] = 0;
        ++dropped;
      }
    // A pose block left with fewer than 3 receivers is not determined: all of
    // its hits go (its revolutions are reported as rejected).
    std::vector<std::set<int>> left(in.blocks.size());
    for (size_t i = 0; i < in.hits.size(); ++i)
      if (use[i]) left[in.hits[i].block].insert(in.hits[i].receiver_id);
    for (size_t i = 0; i < in.hits.size(); ++i)
      if (use[i] && left[in.hits[i].block].size() < 3) {
        use[i] = 0;
        ++dropped;
      }
    const size_t kept = static_cast<size_t>(std::count(use.begin(), use.end(), 1));
    if (static_cast<double>(in.hits.size() - kept) > opt.max_outlier_fraction * static_cast<double>(in.hits.size())) {
      res.final_ = Stats(r, std::vector<char>(in.hits.size(), 1));
      res.solve_seconds = Since(t_solve);
      res.ceres_report = summary.BriefReport();
      return fail(CalibrationStatus::kModelMismatch,
                  std::to_string(in.hits.size() - kept) + " of " + std::to_string(in.hits.size()) +
                      " receiver hits of " + src + " are outliers (residual above " +
                      Fmt("%.1f", opt.outlier_threshold) + " sigma, or their revolution left with fewer than 3 "
                      "receivers) after pass " + std::to_string(pass) + " (residual RMS " +
                      Fmt("%.1f", res.final_.rms_sigma) + " sigma), more than max_outlier_fraction " +
                      Fmt("%.2f", opt.max_outlier_fraction) + ": the model does not fit the recording (" +
                      (moving ? "the motion between neighbouring revolutions is not smooth enough for "
                                "--motion-window, or the recording is not a continuous drive (--motion stations?)"
                              : "the transmitter moved during a station (--motion moving?)") +
                      ", the configured sigma is too small, or the starting configuration is far off)");
    }
    if (dropped > 0) {
      progress(std::to_string(dropped) + " receiver hits with a residual above " + Fmt("%.1f", opt.outlier_threshold) +
               " sigma left out");
      BuildProblem(in, opt, roles, use, &m);
      solve("outliers left out", true);
    } else if (pass > 0) {
      // No outliers: the last pass is run to convergence.
      solve("final", true);
    }
  }
  res.solve_seconds = Since(t_solve);
  res.ceres_report = summary.BriefReport();
  res.parameters = summary.num_effective_parameters;
  res.residual_blocks = summary.num_residual_blocks;

  // Outliers against the final values (every input hit, used or not).
  {
    // Hits left out in pass 2 have no cost function in the problem: build
    // one over every hit (no solve) to evaluate them all, then the solved one again.
    const std::vector<char> everything(in.hits.size(), 1);
    const bool left_out = std::find(use.begin(), use.end(), 0) != use.end();
    if (left_out) {
      BuildProblem(in, opt, roles, everything, &m);
      HitResiduals(in, &m, &r);
    }
    res.final_ = Stats(r, use);
    std::map<int, std::pair<int, int>> rev_counts;  // revolution -> (plane hits, outliers)
    std::map<int, std::array<double, 3>> rx;        // receiver -> (plane hits, outliers, sum sq of inliers)
    for (size_t i = 0; i < in.hits.size(); ++i) {
      const HitObservation& h = in.hits[i];
      for (int k = 0; k < 2; ++k) {
        const double x = r[i][k];
        const bool out = std::fabs(x) > opt.outlier_threshold;
        rev_counts[h.revolution].first++;
        rx[h.receiver_id][0]++;
        if (out) {
          rev_counts[h.revolution].second++;
          rx[h.receiver_id][1]++;
          res.outliers.push_back({h.revolution, in.revolutions[h.revolution].sweep, h.receiver_id, k + 1, x});
        } else {
          rx[h.receiver_id][2] += x * x;
        }
      }
    }
    for (const auto& [rev, c] : rev_counts)
      if (c.second >= opt.rejected_revolution_fraction * c.first) res.rejected_revolutions.push_back(in.revolutions[rev].sweep);
    double chi2 = 0;
    int nres = 0;
    for (const auto& [id, c] : rx) {
      chi2 += c[2];
      nres += static_cast<int>(c[0] - c[1]);
    }
    const int dof = nres - 6 * static_cast<int>(in.blocks.size()) - lay.size;
    res.chi2_per_dof = dof > 0 ? chi2 / dof : 0;
    for (const auto& l : in.landmarks.all()) {
      LandmarkEstimate e;
      e.id = l.id;
      e.role = roles.prior.count(l.id) ? LandmarkEstimate::Role::kPrior
               : std::count(in.located.begin(), in.located.end(), l.id) ? LandmarkEstimate::Role::kLocated
               : roles.free_.count(l.id) ? LandmarkEstimate::Role::kFree
                                         : LandmarkEstimate::Role::kFixed;
      e.start = l.p;
      e.estimate = m.L.count(l.id) ? Vec3(m.L.at(l.id).data()) : l.p;
      if (rx.count(l.id)) {
        const auto& c = rx.at(l.id);
        e.hits = static_cast<int>(c[0]);
        e.outliers = static_cast<int>(c[1]);
        e.rms_sigma = c[0] > c[1] ? std::sqrt(c[2] / (c[0] - c[1])) : 0;
        e.flagged = e.outliers >= 3 && e.outliers > opt.rejected_receiver_fraction * e.hits;
        if (e.flagged) res.flagged_receivers.push_back(l.id);
      }
      res.landmarks.push_back(e);
    }
    if (left_out) BuildProblem(in, opt, roles, use, &m);
  }
  for (int k = 0; k < 2; ++k) {
    res.planes[k].start = in.calib.planes[k];
    res.planes[k].estimate = m.PlaneEstimate(k);
    res.planes[k].estimated = opt.estimate_planes;
  }
  res.poses.resize(in.blocks.size());
  for (size_t b = 0; b < in.blocks.size(); ++b) {
    const auto& p = m.poses[b];
    res.poses[b] = Pose::FromQuaternion(Eigen::Quaterniond(p[3], p[0], p[1], p[2]), Vec3(p[4], p[5], p[6]));
  }
  if (!summary.IsSolutionUsable() || summary.termination_type == ceres::NO_CONVERGENCE) {
    res.total_seconds = Since(t_start);
    res.status = CalibrationStatus::kNotConverged;
    res.message = "the adjustment did not converge: " + summary.BriefReport();
    return res;
  }
  // The solution must still be determined (a start can be, an end not).
  after_solve = true;
  if (!check_excitation(&res)) {
    res.total_seconds = Since(t_start);
    return res;
  }

  if (opt.compute_covariance && lay.size > 0) {
    const auto t_cov = Clock::now();
    ceres::Covariance::Options co;
    co.num_threads = opt.num_threads;
    ceres::Covariance cov(co);
    std::vector<std::pair<const double*, const double*>> pairs;
    for (int id : lay.lm_ids) pairs.push_back({m.L.at(id).data(), m.L.at(id).data()});
    if (opt.estimate_planes) {
      pairs.push_back({m.p1, m.p1});
      pairs.push_back({m.n2, m.n2});
      pairs.push_back({&m.d2, &m.d2});
    }
    if (!cov.Compute(pairs, m.problem.get())) {
      res.status = CalibrationStatus::kCovarianceFailed;
      res.message = "ceres::Covariance failed (the Jacobian is rank deficient at the solution)";
      res.total_seconds = Since(t_start);
      return res;
    }
    for (auto& e : res.landmarks)
      if (lay.lm_offset.count(e.id)) {
        Eigen::Matrix<double, 3, 3, Eigen::RowMajor> c;
        cov.GetCovarianceBlock(m.L.at(e.id).data(), m.L.at(e.id).data(), c.data());
        e.cov = c;
      }
    if (opt.estimate_planes) {
      double c1;
      cov.GetCovarianceBlockInTangentSpace(m.p1, m.p1, &c1);
      Eigen::Matrix<double, 2, 1> P1;
      m.circle.PlusJacobian(m.p1, P1.data());
      // The tilt's tangent is an angle (orthonormal basis of the circle's tangent).
      const Vec3 dn1 = Vec3(-m.sin_az1 * P1(0), m.cos_az1 * P1(0), P1(1));
      res.planes[0].normal_cov = c1 * dn1 * dn1.transpose();
      Eigen::Matrix<double, 3, 3, Eigen::RowMajor> c2;
      cov.GetCovarianceBlock(m.n2, m.n2, c2.data());
      res.planes[1].normal_cov = c2;
      cov.GetCovarianceBlock(&m.d2, &m.d2, &res.planes[1].d_var);
      for (auto& p : res.planes) {
        Eigen::SelfAdjointEigenSolver<Mat3> es(p.normal_cov);
        p.sigma_normal = std::sqrt(std::max(0.0, es.eigenvalues()(2)));
        p.sigma_d = std::sqrt(std::max(0.0, p.d_var));
      }
    }
    res.covariance_seconds = Since(t_cov);
    progress("covariance (ceres::Covariance) in " + Fmt("%.2f", res.covariance_seconds) + " s");
  }
  // Converged is not enough: the residuals must be the noise the sigma
  // assume, or the covariances above are optimistic and the values biased.
  const double plane_hits = 2.0 * static_cast<double>(in.hits.size());
  const double out_frac = plane_hits > 0 ? static_cast<double>(res.outliers.size()) / plane_hits : 0;
  const char* model_hint = moving ? "the motion model does not follow the path (try a shorter --motion-window, or "
                                    "drive more smoothly), the configured sigma is too small, or the timings have "
                                    "systematic errors"
                                  : "the transmitter moved during stations, the configured sigma is too small, or "
                                    "the timings have systematic errors";
  if (out_frac > opt.max_outlier_fraction) {
    res.total_seconds = Since(t_start);
    res.status = CalibrationStatus::kModelMismatch;
    res.message = Fmt("%.1f", 100 * out_frac) + " % of the plane hits of " + src + " are outliers at the solution (" +
                  std::to_string(res.outliers.size()) + " beyond " + Fmt("%.1f", opt.outlier_threshold) +
                  " sigma), more than max_outlier_fraction " + Fmt("%.2f", opt.max_outlier_fraction) + ": " +
                  model_hint + "; the estimates are not to be used";
    return res;
  }
  if (res.chi2_per_dof > opt.max_chi2_per_dof) {
    res.total_seconds = Since(t_start);
    res.status = CalibrationStatus::kModelMismatch;
    res.message = "chi2/dof " + Fmt("%.3f", res.chi2_per_dof) + " of " + src + " exceeds max_chi2_per_dof " +
                  Fmt("%.2f", opt.max_chi2_per_dof) + " (the residuals are " +
                  Fmt("%.2f", std::sqrt(res.chi2_per_dof)) + " x the configured sigma " +
                  Fmt("%.2f", in.calib.sigma / kArcsec) + " arcsec): " + model_hint +
                  "; the sigma would be optimistic: the estimates are not to be used";
    return res;
  }
  // The motion refits must have settled (see the refit loop): where the
  // fixed-point iteration converges slowly (a circle at constant tilt: each
  // refit moves 0.84 x the one before), the values after max_twist_refits are
  // still on their way, by more than their sigma.
  if (res.refit_count >= 2 && res.refit_to_go_sigma > opt.refit_tolerance_sigma) {
    res.total_seconds = Since(t_start);
    res.status = CalibrationStatus::kNotConverged;
    res.message = "the motion refits have not settled on " + src + " after " + std::to_string(res.refit_count) +
                  " (max_twist_refits): the last moved the calibration " + Fmt("%.2f", res.refit_last_sigma) +
                  " sigma, " + Fmt("%.2f", res.refit_rate) + " x the refit before, about " +
                  (std::isfinite(res.refit_to_go_sigma) ? Fmt("%.1f", res.refit_to_go_sigma) : std::string("an unbounded")) +
                  " sigma still to go (refit_tolerance_sigma " + Fmt("%.2f", opt.refit_tolerance_sigma) +
                  "): on this path the motion fitted to the poses and the calibration trade off against each other "
                  "(a circle at constant tilt, turning one way, is the known case: its refits converge slowly and "
                  "to values several sigma off); record the calibration drive (docs/calibration.md: turns both "
                  "ways, the transmitter tilted)";
    return res;
  }
  res.status = CalibrationStatus::kOk;
  res.message = "OK: " + summary.BriefReport();
  res.total_seconds = Since(t_start);
  return res;
}

BlockMotion FitMotion(const std::vector<Pose>& poses, const std::vector<double>& t_s, int k, int window,
                      double max_gap_s, int degree) {
  BlockMotion bm;
  // Least squares of d_i = x tau_i + y tau_i^2 / 2 (+ z tau_i^3 / 6) per
  // axis: G c = q with the basis f(tau) = (tau, tau^2/2, tau^3/6).
  Mat3 G = Mat3::Zero();
  Mat3 qp = Mat3::Zero(), qr = Mat3::Zero();  // rows: basis function; columns: axis
  int n_nb = 0;
  const int n = static_cast<int>(poses.size());
  for (int i = std::max(0, k - window); i <= std::min(n - 1, k + window); ++i) {
    const double tau = t_s[i] - t_s[k];
    if (i == k || std::fabs(tau) > max_gap_s) continue;
    ++n_nb;
    const Vec3 f(tau, 0.5 * tau * tau, tau * tau * tau / 6);
    G += f * f.transpose();
    const Vec3 dp = poses[i].T - poses[k].T, dr = so3::Log(poses[i].C * poses[k].C.transpose());
    qp += f * dp.transpose();
    qr += f * dr.transpose();
  }
  if (n_nb == 0 || !(G(0, 0) > 0)) return bm;
  const int m = degree >= 3 && n_nb >= 6 ? 3 : (n_nb >= 4 ? 2 : 1);
  using Small = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 3, 3>;  // no heap
  for (int order = m; order >= 1; --order) {
    const Small Gm = G.topLeftCorner(order, order);
    Eigen::LDLT<Small> ldlt(Gm);
    if (order > 1 && (ldlt.info() != Eigen::Success || !(ldlt.rcond() > 1e-12))) continue;
    const Small cp = ldlt.solve(qp.topRows(order)), cr = ldlt.solve(qr.topRows(order));
    bm.twist.v = cp.row(0).transpose();
    bm.twist.w = cr.row(0).transpose();
    if (order >= 2) {
      bm.accel = cp.row(1).transpose();
      bm.ang_accel = cr.row(1).transpose();
    }
    break;
  }
  return bm;
}

bool LocateReceiver(const CalibrationInput& in, int id, Vec3* L, std::string* why) {
  // Each revolution's two hit angles put the receiver on a line of the body
  // frame (docs/model.md, eq. 26; with the block's motion when moving); at the
  // block's starting pose that is a line of N. The receiver is the point
  // closest to all of them (least squares), twice: the second time without
  // the lines further than 5 x the median distance (wrong starting poses).
  struct Line {
    Vec3 a, u;
  };
  std::vector<Line> lines;
  for (const auto& h : in.hits) {
    if (h.receiver_id != id) continue;
    const PoseBlock& b = in.blocks[h.block];
    // The pose at the hit's revolution strobe (a station's is its pose).
    const double t0 = h.dt[0] - h.theta[0] / in.calib.omega;
    const Pose p = Propagate(b.pose, b.twist, t0);
    BodyLine bl;
    const Vec3 vb = p.C.transpose() * b.twist.v;
    const double spin = (p.C.transpose() * b.twist.w).z();
    if (!BodyLineFromAnglesMoving(in.calib, h.theta[0], h.theta[1], in.calib.omega, spin, vb, &bl)) continue;
    lines.push_back({p.T + p.C * bl.point, p.C * bl.dir});
  }
  if (lines.size() < 2) {
    *why = "seen in " + std::to_string(lines.size()) +
           " revolution(s) of the recording with a usable pose: it cannot be located (record it from several "
           "positions metres apart)";
    return false;
  }
  std::vector<double> dist(lines.size(), 0.0);
  double gate = std::numeric_limits<double>::infinity();
  for (int pass = 0; pass < 2; ++pass) {
    Mat3 M = Mat3::Zero();
    Vec3 q = Vec3::Zero();
    int n = 0;
    for (size_t i = 0; i < lines.size(); ++i) {
      if (dist[i] > gate) continue;
      const Mat3 P = Mat3::Identity() - lines[i].u * lines[i].u.transpose();
      M += P;
      q += P * lines[i].a;
      ++n;
    }
    Eigen::SelfAdjointEigenSolver<Mat3> es(M / n);
    // The smallest eigenvalue of the mean projector is ~ the spread of the
    // line directions squared (rad^2): below 1e-4 (0.6 deg) the lines are
    // nearly parallel and the distance along them is not measured.
    if (!(es.eigenvalues()(0) > 1e-4)) {
      *why = "its " + std::to_string(n) +
             " lines of sight in the recording are (nearly) parallel (spread " +
             Fmt("%.2g", std::sqrt(std::max(0.0, es.eigenvalues()(0))) / kDeg) +
             " deg): its distance is not measured; record it from positions metres apart";
      return false;
    }
    *L = M.ldlt().solve(q);
    for (size_t i = 0; i < lines.size(); ++i) {
      const Vec3 d = *L - lines[i].a;
      dist[i] = (d - lines[i].u * lines[i].u.dot(d)).norm();
    }
    std::vector<double> s = dist;
    std::nth_element(s.begin(), s.begin() + s.size() / 2, s.end());
    gate = std::max(5 * s[s.size() / 2], 1e-4);
  }
  // On the lit side of the fans (s > 0 along the lines).
  int ahead = 0;
  for (const auto& l : lines) ahead += l.u.dot(*L - l.a) > 0;
  if (2 * ahead < static_cast<int>(lines.size())) {
    *why = "the point closest to its lines of sight lies behind the transmitter for most of them: the lines do not "
           "locate it (check the recording)";
    return false;
  }
  return true;
}

bool ApplyHold(const std::vector<int>& hold, CalibrationInput* in, std::string* error) {
  if (hold.empty()) return true;
  for (int id : hold)
    if (!in->landmarks.Find(id)) {
      *error = "--hold: landmark " + std::to_string(id) + " is not in the configuration";
      return false;
    }
  for (const auto& l : in->landmarks.all()) {
    LandmarkSurvey& s = in->survey[l.id];
    if (std::find(hold.begin(), hold.end(), l.id) != hold.end()) {
      s.kind = LandmarkSurvey::Kind::kFixed;
      s.has_sigma = false;
    } else {
      s.kind = LandmarkSurvey::Kind::kApproximate;
    }
  }
  return true;
}

bool PrepareRecording(const std::vector<TimedRevolution>& revs, const Config& cfg, const PluginHost& host,
                      const RecordingOptions& opt, const std::string& source, CalibrationInput* out,
                      RecordingSummary* summary, std::string* error) {
  *summary = RecordingSummary();
  summary->revolutions_read = static_cast<int>(revs.size());
  auto warn = [&](const std::string& w) {
    if (summary->warnings.size() < 50) summary->warnings.push_back(w);
  };
  const TransmitterConfig* tx = nullptr;
  if (opt.transmitter_id >= 0) {
    tx = cfg.FindTransmitter(opt.transmitter_id);
    if (!tx) {
      *error = cfg.path + ": transmitter " + std::to_string(opt.transmitter_id) + " is not in the configuration";
      return false;
    }
  } else if (cfg.transmitters.size() == 1) {
    tx = &cfg.transmitters.front();
  } else {
    *error = cfg.path + ": " + std::to_string(cfg.transmitters.size()) +
             " transmitters configured: name the one to calibrate (--transmitter)";
    return false;
  }
  for (const auto& rv : revs)
    if (rv.transmitter_id != tx->calib.id) {
      *error = source + ":" + std::to_string(rv.first_line) + ": transmitter_id: " + std::to_string(rv.transmitter_id) +
               " is not the transmitter being calibrated (" + std::to_string(tx->calib.id) + " in " + cfg.path +
               "): a recording of another transmitter, or of several (split it, or choose with --transmitter)";
      return false;
    }
  TransmitterConfig t = *tx;
  Config c2 = cfg;
  c2.tracking.estimator = TrackingOptions::Estimator::kChain;
  c2.monitoring.enabled = false;  // the starting configuration is wrong by design: nothing to monitor
  std::string e;
  auto pipe = Pipeline::Create(host, t, c2, &e);
  if (!pipe) {
    *error = e;
    return false;
  }
  *out = CalibrationInput();
  out->calib = tx->calib;
  out->landmarks = cfg.landmarks;
  out->survey = cfg.landmark_survey;
  out->source = source;
  OmegaEstimator omega_est(tx->calib.omega, tx->calib.omega_tolerance);
  const int64_t t_origin = revs.empty() || revs.front().hits.empty() ? 0 : revs.front().hits.front().t0;

  struct Rev {
    int index;
    int64_t t0;
    double omega;
    std::vector<Observation> obs;
    std::vector<Observation> unsurveyed;  // hits of survey: unknown receivers
    SolveResult res;
  };
  std::vector<Rev> all;  // revolutions with >= 3 receivers (with or without an OK starting pose)
  for (size_t i = 0; i < revs.size(); ++i) {
    const TimedRevolution& rv = revs[i];
    if (rv.hits.empty()) continue;
    const int64_t t0 = rv.hits.front().t0;
    Rev r;
    r.index = static_cast<int>(i);
    r.t0 = t0;
    r.omega = omega_est.Update(t0);
    for (const auto& h : rv.hits) {
      const std::string where = source + ":" + std::to_string(rv.first_line) + ": sweep " + std::to_string(rv.sweep) +
                                " receiver " + std::to_string(h.receiver_id);
      const Landmark* lm = cfg.landmarks.Find(h.receiver_id);
      const bool unsurveyed =
          !lm && std::find(cfg.unsurveyed.begin(), cfg.unsurveyed.end(), h.receiver_id) != cfg.unsurveyed.end();
      if (!lm && !unsurveyed) {
        *error = where + ": receiver_id: " + std::to_string(h.receiver_id) + " is not a landmark of " + cfg.path +
                 " (a new receiver to locate: add it to landmarks as {id: " + std::to_string(h.receiver_id) +
                 ", survey: unknown})";
        return false;
      }
      Observation o;
      o.receiver_id = h.receiver_id;
      o.landmark = lm ? lm->p : Vec3::Zero();
      if (h.t0 != t0 || !TimingToAngles(h, r.omega, &o.theta[0], &o.theta[1], &e)) {
        warn(where + ": " + (h.t0 != t0 ? std::string("strobe differs from the revolution's") : e) + "; hit skipped");
        summary->hits_skipped++;
        continue;
      }
      bool dup = false;
      for (const auto& x : r.obs) dup |= x.receiver_id == o.receiver_id;
      for (const auto& x : r.unsurveyed) dup |= x.receiver_id == o.receiver_id;
      if (dup) {
        warn(where + ": receiver twice in the revolution; hit skipped");
        summary->hits_skipped++;
        continue;
      }
      // A receiver without coordinates takes no part in the starting pose.
      (unsurveyed ? r.unsurveyed : r.obs).push_back(o);
    }
    std::string stages;
    pipe->Solve(r.obs.data(), static_cast<int>(r.obs.size()), r.omega, (t0 - t_origin) * 1e-9, &r.res, &stages);
    if (r.obs.size() < 3) {
      summary->no_start_pose++;
      continue;
    }
    all.push_back(std::move(r));
  }

  auto add_hits = [&](const Rev& r, int block, double dt_origin) {
    RevolutionInfo info;
    info.sweep = revs[r.index].sweep;
    info.line = revs[r.index].first_line;
    info.block = block;
    out->revolutions.push_back(info);
    for (int pass = 0; pass < 2; ++pass)
    for (const auto& o : pass == 0 ? r.obs : r.unsurveyed) {
      HitObservation h;
      h.block = block;
      h.revolution = static_cast<int>(out->revolutions.size()) - 1;
      h.receiver_id = o.receiver_id;
      for (int k = 0; k < 2; ++k) {
        h.theta[k] = o.theta[k];
        h.dt[k] = dt_origin + o.theta[k] / r.omega;
      }
      out->hits.push_back(h);
    }
  };
  if (opt.motion == RecordingOptions::Motion::kStations) {
    // At rest a receiver's hit angles repeat to the noise; driving at 0.2 m/s
    // they change by minutes of arc per revolution. A revolution belongs to
    // the current station when at least half of the receivers it shares with
    // the station's first revolution (and at least 3) have both angles within
    // the tolerance (an outlier hit does not split a station).
    auto same_station = [&](const Rev& a, const Rev& b) {
      int common = 0, agree = 0;
      for (const auto& x : a.obs)
        for (const auto& y : b.obs)
          if (x.receiver_id == y.receiver_id) {
            ++common;
            agree += std::fabs(WrapPi(x.theta[0] - y.theta[0])) <= opt.station_tolerance_rad &&
                     std::fabs(WrapPi(x.theta[1] - y.theta[1])) <= opt.station_tolerance_rad;
          }
      return common >= 3 && 2 * agree >= common;
    };
    size_t i = 0;
    while (i < all.size()) {
      size_t j = i + 1;
      // A single revolution that does not agree, followed by one that does, is
      // kept in the station (its hits become outliers of the adjustment).
      while (j < all.size() &&
             (same_station(all[i], all[j]) || (j + 1 < all.size() && same_station(all[i], all[j + 1]))))
        ++j;
      // The starting pose: of the revolution with an OK pose whose position is
      // closest to the median position of the station's OK poses.
      std::vector<const Rev*> ok;
      for (size_t k = i; k < j; ++k)
        if (HasPose(all[k].res.status)) ok.push_back(&all[k]);
      if (static_cast<int>(j - i) < opt.min_station_revolutions) {
        summary->transit_revolutions += static_cast<int>(j - i);
      } else if (ok.empty()) {
        summary->no_start_pose += static_cast<int>(j - i);
      } else {
        Vec3 med;
        for (int a = 0; a < 3; ++a) {
          std::vector<double> v;
          for (const Rev* r : ok) v.push_back(r->res.pose.T[a]);
          std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
          med[a] = v[v.size() / 2];
        }
        const Rev* best = ok.front();
        for (const Rev* r : ok)
          if ((r->res.pose.T - med).norm() < (best->res.pose.T - med).norm()) best = r;
        PoseBlock b;
        b.pose = best->res.pose;
        b.first_revolution = static_cast<int>(out->revolutions.size());
        b.revolutions = static_cast<int>(j - i);
        out->blocks.push_back(b);
        for (size_t k = i; k < j; ++k) add_hits(all[k], static_cast<int>(out->blocks.size()) - 1, 0.0);
      }
      i = j;
    }
  } else {
    // Moving: one pose block per revolution at its strobe; the twist from the
    // neighbouring revolutions' starting poses (held in the adjustment).
    std::vector<Rev> ok;
    for (auto& r : all) {
      if (HasPose(r.res.status))
        ok.push_back(std::move(r));
      else
        summary->no_start_pose++;
    }
    // A starting pose far from the median position of its +-5 neighbours is a
    // wrong single-revolution solution (a mirror solution of the closed form,
    // a poor geometry): left out, it would pull its neighbours' motion and
    // the first passes of the adjustment.
    // (Taking the nearest unscreened neighbour's pose instead, carried with
    // its motion, kept 9 % more revolutions of the tilted drive and was fine
    // on some seeds; on others the kept revolutions' hits sat far from any
    // pose and made the motion refits oscillate by several sigma: residual
    // RMS 7-16 sigma through 12 refits, calibration drive seed 3.)
    // The neighbourhood is symmetric (+-h, h <= 5, the revolution itself
    // included: an odd count whose median is the revolution's own position
    // on a straight stretch, at any speed). It used to be the 10 neighbours
    // without it, whose median is the next revolution's position: at 1 m/s
    // (33 mm per revolution) that screened out every revolution, and at
    // 0.35 m/s it took 12 of the 20 mm. Within 2 of either end of the
    // recording the +-5 neighbours as before.
    std::vector<Rev> good;
    for (size_t k = 0; k < ok.size(); ++k) {
      Vec3 med = ok[k].res.pose.T;
      std::vector<double> v[3];
      const size_t h = std::min<size_t>({5, k, ok.size() - 1 - k});
      const bool symmetric = h >= 2;
      const size_t lo = symmetric ? k - h : (k >= 5 ? k - 5 : 0);
      const size_t hi = symmetric ? k + h + 1 : std::min(ok.size(), k + 6);
      for (size_t i = lo; i < hi; ++i)
        if ((symmetric || i != k) && std::llabs(ok[i].t0 - ok[k].t0) < 500000000LL)
          for (int a = 0; a < 3; ++a) v[a].push_back(ok[i].res.pose.T[a]);
      if (v[0].size() >= 4) {
        for (int a = 0; a < 3; ++a) {
          std::nth_element(v[a].begin(), v[a].begin() + v[a].size() / 2, v[a].end());
          med[a] = v[a][v[a].size() / 2];
        }
      }
      if ((ok[k].res.pose.T - med).norm() > opt.start_pose_outlier_m) {
        summary->no_start_pose++;
        summary->start_pose_outliers++;
        warn(source + ":" + std::to_string(revs[ok[k].index].first_line) + ": sweep " +
             std::to_string(revs[ok[k].index].sweep) + ": starting pose " +
             std::to_string(1e3 * (ok[k].res.pose.T - med).norm()) +
             " mm from its neighbours' median; revolution left out");
        continue;
      }
      good.push_back(std::move(ok[k]));
    }
    ok.clear();
    std::vector<Pose> poses;
    std::vector<double> ts;
    for (const auto& r : good) {
      poses.push_back(r.res.pose);
      ts.push_back((r.t0 - t_origin) * 1e-9);
    }
    for (size_t k = 0; k < good.size(); ++k) {
      PoseBlock blk;
      blk.pose = good[k].res.pose;
      blk.t_s = ts[k];
      // The starting poses are single-revolution solutions with the starting
      // (wrong) calibration: a wide window (+-0.5 s) averages their scatter.
      const BlockMotion bm = FitMotion(poses, ts, static_cast<int>(k), 15);
      blk.twist = bm.twist;
      blk.accel = bm.accel;
      blk.ang_accel = bm.ang_accel;
      blk.first_revolution = static_cast<int>(out->revolutions.size());
      blk.revolutions = 1;
      out->blocks.push_back(blk);
      add_hits(good[k], static_cast<int>(out->blocks.size()) - 1, 0.0);
    }
  }
  summary->revolutions_used = static_cast<int>(out->revolutions.size());
  if (!out->blocks.empty())
    for (int id : cfg.unsurveyed) {
      Vec3 L;
      std::string why;
      if (!LocateReceiver(*out, id, &L, &why)) {
        *error = cfg.path + ":" + std::to_string(cfg.landmark_survey.at(id).line) + ": landmark " + std::to_string(id) +
                 " (survey: unknown): " + why;
        return false;
      }
      out->landmarks.Add({id, L});
      LandmarkSurvey& sv = out->survey[id];
      sv.kind = LandmarkSurvey::Kind::kApproximate;  // estimated, free
      sv.has_sigma = false;
      out->located.push_back(id);
    }
  if (out->blocks.empty()) {
    *error = source + ": no usable revolutions: " + std::to_string(summary->revolutions_read) + " read, " +
             std::to_string(summary->no_start_pose) + " without a starting pose, " +
             std::to_string(summary->transit_revolutions) + " in stations shorter than " +
             std::to_string(opt.min_station_revolutions) + " revolutions";
    return false;
  }
  return true;
}

}  // namespace lps::calib
