// The Pinocchio models of stance_fast: the full robot, rebuilt from the Python model's
// numbers, and a legs-only model for the controller's relative kinematics.
#pragma once

#include <pinocchio/multibody.hpp>
#include <pinocchio/spatial.hpp>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "api.h"

namespace pinocchio
{
  // Only the joints a robot file can produce (free flyer; revolute and prismatic about
  // x, y, z): a 9-type variant compiles ~3x faster than the 25-type default one.
  template<typename _Scalar, int _Options>
  struct StanceJointCollectionTpl
  {
    typedef _Scalar Scalar;
    static constexpr int Options = _Options;
    typedef JointModelRevoluteTpl<Scalar, Options, 0> JointModelRX;
    typedef JointModelRevoluteTpl<Scalar, Options, 1> JointModelRY;
    typedef JointModelRevoluteTpl<Scalar, Options, 2> JointModelRZ;
    typedef JointModelPrismaticTpl<Scalar, Options, 0> JointModelPX;
    typedef JointModelPrismaticTpl<Scalar, Options, 1> JointModelPY;
    typedef JointModelPrismaticTpl<Scalar, Options, 2> JointModelPZ;
    typedef JointModelFreeFlyerTpl<Scalar, Options> JointModelFreeFlyer;
    typedef JointModelCompositeTpl<Scalar, Options, StanceJointCollectionTpl> JointModelComposite;
    typedef JointModelMimicTpl<Scalar, Options, StanceJointCollectionTpl> JointModelMimic;
    typedef boost::variant<
      JointModelRX, JointModelRY, JointModelRZ, JointModelFreeFlyer, JointModelPX, JointModelPY,
      JointModelPZ, boost::recursive_wrapper<JointModelComposite>,
      boost::recursive_wrapper<JointModelMimic>>
      JointModelVariant;
    typedef JointDataRevoluteTpl<Scalar, Options, 0> JointDataRX;
    typedef JointDataRevoluteTpl<Scalar, Options, 1> JointDataRY;
    typedef JointDataRevoluteTpl<Scalar, Options, 2> JointDataRZ;
    typedef JointDataPrismaticTpl<Scalar, Options, 0> JointDataPX;
    typedef JointDataPrismaticTpl<Scalar, Options, 1> JointDataPY;
    typedef JointDataPrismaticTpl<Scalar, Options, 2> JointDataPZ;
    typedef JointDataFreeFlyerTpl<Scalar, Options> JointDataFreeFlyer;
    typedef JointDataCompositeTpl<Scalar, Options, StanceJointCollectionTpl> JointDataComposite;
    typedef JointDataMimicTpl<Scalar, Options, StanceJointCollectionTpl> JointDataMimic;
    typedef boost::variant<
      JointDataRX, JointDataRY, JointDataRZ, JointDataFreeFlyer, JointDataPX, JointDataPY,
      JointDataPZ, boost::recursive_wrapper<JointDataComposite>,
      boost::recursive_wrapper<JointDataMimic>>
      JointDataVariant;
  };
} // namespace pinocchio

namespace sf
{
  namespace pin = pinocchio;
  typedef pin::ModelTpl<double, 0, pin::StanceJointCollectionTpl> Model;
  typedef pin::DataTpl<double, 0, pin::StanceJointCollectionTpl> Data;
  typedef Model::JointModel JointModel;
  typedef Eigen::VectorXd Vec;
  typedef Eigen::MatrixXd Mat;
  typedef Eigen::Vector2d Vec2;
  typedef Eigen::Vector3d Vec3;
  typedef Eigen::Matrix3d Mat3;
  typedef Eigen::Matrix<double, 6, 1> Vec6;
  typedef Eigen::Matrix<double, 6, 6> Mat6;
  typedef Eigen::Matrix<double, 6, Eigen::Dynamic> Mat6x;
  typedef Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> MatR;

  const double kPitchTol = 1e-6;       // stance.kinematics.PITCH_SINGULAR_TOL [rad]
  const double kSingularRcond = 1e-14; // stance.dynamics.SINGULAR_RCOND
  const double kHoldTol = 1e-9;        // stance.joint_limits.HOLD_TOL [rad | m]
  const double kMinNormalForce = 1e-9; // stance.zmp.MIN_NORMAL_FORCE [N]
  const double kNaN = std::numeric_limits<double>::quiet_NaN();
  const pin::ReferenceFrame LWA = pin::LOCAL_WORLD_ALIGNED;

  enum Status
  {
    OK = 0,
    NONFINITE_STATE = 1, // q or v NaN/inf at the start of a step
    H_NOT_PD = 2,        // the factorisation of H + dt D failed
    NONFINITE_ACC = 3,   // accelerations NaN/inf
    CONTACT_ERROR = 4,   // max |e_c| beyond max_contact_error
    RPY_SINGULAR = 5,    // matrix_to_rpy at |pitch| = 90 deg (raises in Python)
    JTHETA_SINGULAR = 6, // J_theta_inv at cos(pitch) = 0 (raises in Python)
    QP_NOT_CONFIGURED = 7, // a QP law run without sf_qp_configure
    MUJOCO_FAILED = 8,     // MuJoCo's step failed (bad acceleration, a NaN state)
    FELL = 9,              // a part other than a sole touches MuJoCo's floor
  };

  struct KinematicsFailure
  {
    int status;
    double pitch; // [rad]
  };

  inline pin::SE3 se3_from(const double * p12)
  {
    Mat3 R;
    R << p12[0], p12[1], p12[2], p12[3], p12[4], p12[5], p12[6], p12[7], p12[8];
    return pin::SE3(R, Vec3(p12[9], p12[10], p12[11]));
  }

  inline JointModel make_joint(int type)
  {
    switch (type)
    {
    case 0:
      return JointModel(pin::JointModelFreeFlyerTpl<double, 0>());
    case 1:
      return JointModel(pin::JointModelRevoluteTpl<double, 0, 0>());
    case 2:
      return JointModel(pin::JointModelRevoluteTpl<double, 0, 1>());
    case 3:
      return JointModel(pin::JointModelRevoluteTpl<double, 0, 2>());
    case 4:
      return JointModel(pin::JointModelPrismaticTpl<double, 0, 0>());
    case 5:
      return JointModel(pin::JointModelPrismaticTpl<double, 0, 1>());
    case 6:
      return JointModel(pin::JointModelPrismaticTpl<double, 0, 2>());
    default:
      throw std::invalid_argument("joint type");
    }
  }

  // The Python model's joints, inertias (copied, not appended: bit-identical), armature,
  // gravity and the given frames (frame f of the spec is frame f + 1 here).
  inline Model build_model(const SfModelSpec & s)
  {
    Model m;
    for (int i = 0; i < s.njoints; ++i)
    {
      const double * in = s.inertia + 13 * i;
      Mat3 I;
      I << in[4], in[5], in[6], in[7], in[8], in[9], in[10], in[11], in[12];
      const pin::JointIndex id = m.addJoint(
        (pin::JointIndex)s.parent[i], make_joint(s.type[i]), se3_from(s.placement + 12 * i),
        "j" + std::to_string(i + 1));
      m.inertias[id] = pin::Inertia(in[0], Vec3(in[1], in[2], in[3]), I);
    }
    for (int i = 0; i < m.nv; ++i)
      m.armature[i] = s.armature[i];
    m.gravity.linear(Vec3(s.gravity[0], s.gravity[1], s.gravity[2]));
    for (int f = 0; f < s.nframes; ++f)
      m.addFrame(pin::Frame(
        "f" + std::to_string(f), (pin::JointIndex)s.frame_joint[f], 0,
        se3_from(s.frame_placement + 12 * f), pin::OP_FRAME));
    return m;
  }

  // The legs of a floating-base model as a fixed-base model: the joints in `keep` (full
  // joint ids, each a child of the root or of another kept joint), the root replaced by
  // the universe, and the full model's frames 1..nframes on them. With the base at the
  // identity and at rest, its kinematics equal the full model's bit for bit.
  struct Legs
  {
    Model model;
    std::vector<int> joint_of;     // full joint id -> legs joint id (0: not kept)
    std::vector<int> q_full;       // legs q index -> full q index
    std::vector<int> v_full;       // legs v index -> full v index
    std::vector<int> v_legs;       // full v index -> legs v index (-1: not kept)

    Legs(const Model & full, const std::vector<int> & keep)
    : joint_of(full.njoints, 0)
    , v_legs(full.nv, -1)
    {
      for (int j = 2; j < full.njoints; ++j)
      {
        bool kept = false;
        for (int x : keep)
          kept = kept || x == j;
        if (!kept)
          continue;
        const int p = (int)full.parents[j];
        if (p != 1 && joint_of[p] == 0)
          throw std::invalid_argument("leg joint whose parent is neither the root nor a leg");
        const pin::JointIndex id = model.addJoint(
          p == 1 ? 0 : (pin::JointIndex)joint_of[p], full.joints[j], full.jointPlacements[j],
          full.names[j]);
        model.inertias[id] = full.inertias[j];
        joint_of[j] = (int)id;
        for (int d = 0; d < full.joints[j].nq(); ++d)
          q_full.push_back(full.joints[j].idx_q() + d);
        for (int d = 0; d < full.joints[j].nv(); ++d)
        {
          v_legs[full.joints[j].idx_v() + d] = (int)v_full.size();
          v_full.push_back(full.joints[j].idx_v() + d);
        }
      }
      for (std::size_t f = 1; f < full.frames.size(); ++f)
      {
        const pin::Frame & fr = full.frames[f];
        if (joint_of[fr.parentJoint] == 0)
          throw std::invalid_argument("a contact frame is not on a leg");
        model.addFrame(pin::Frame(
          fr.name, (pin::JointIndex)joint_of[fr.parentJoint], 0, fr.placement, pin::OP_FRAME));
      }
    }
  };
} // namespace sf
