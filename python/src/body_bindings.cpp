// motionspace.BodyModel: SMPL-family and procedural bodies, differentiable from Python.
#include "bindings.h"
#include "motionspace/body/body_spec.h"
#include "motionspace/geometry/rotation.h"

namespace motionspace::python {
namespace {

/// Rotation matrices [B,J,3,3] from axis-angle poses [B,3J] (SMPL joint order, as smplx and AMASS).
torch::Tensor pose_matrices(const BodyModelImpl& body, const torch::Tensor& poses) {
  if (poses.dim() != 2 || poses.size(1) % 3 != 0)
    throw py::value_error("BodyModel.forward: poses: expected [B,3J] axis-angle, got " + shape_to_string(poses.sizes()));
  const int64_t J = poses.size(1) / 3;
  if (J != body.num_joints() && J != 24)
    throw py::value_error("BodyModel.forward: poses: expected [B," + std::to_string(3 * body.num_joints()) + "] (or the SMPL layout [B,72]), got " +
                          shape_to_string(poses.sizes()));
  return axis_angle_to_matrix(poses.reshape({poses.size(0), J, 3}));
}

py::tuple forward(BodyModelImpl& body, const torch::Tensor& betas, const torch::Tensor& poses, const torch::Tensor& trans) {
  const int64_t B = poses.size(0);
  if (betas.dim() != 2 || betas.size(0) != B || betas.size(1) > body.num_betas())
    throw py::value_error("BodyModel.forward: betas: expected [" + std::to_string(B) + ",k] with k <= " + std::to_string(body.num_betas()) +
                          ", got " + shape_to_string(betas.sizes()));
  if (trans.dim() != 2 || trans.size(0) != B || trans.size(1) != 3)
    throw py::value_error("BodyModel.forward: trans: expected [" + std::to_string(B) + ",3], got " + shape_to_string(trans.sizes()));
  if (betas.scalar_type() != poses.scalar_type() || trans.scalar_type() != poses.scalar_type())
    throw py::value_error("BodyModel.forward: betas, poses and trans must share one dtype");
  const BodyOutput out = body.forward(betas, pose_matrices(body, poses), trans);
  return py::make_tuple(out.vertices, out.joints);
}

/// Moves the model to `device` and its floating buffers to `dtype` (faces stay int64).
void move(BodyModelImpl& body, const py::object& device, const py::object& dtype) {
  if (!device.is_none()) body.to(to_device(device));
  if (dtype.is_none()) return;
  const auto scalar_type = torch::python::detail::py_object_to_dtype(dtype);
  for (auto& buffer : body.named_buffers())
    if (buffer.value().is_floating_point()) buffer.value().set_data(buffer.value().to(scalar_type));
}

}  // namespace

void bind_body(py::module_& m) {
  py::class_<BodyModelImpl, std::shared_ptr<BodyModelImpl>>(m, "BodyModel", R"doc(
A parametric body: template, shape and pose blend shapes, joint regressor, skinning weights and
kinematic tree, evaluated by linear blend skinning. Metres, Y up.)doc")
      .def_static(
          "load", [](const std::string& spec, const py::object& device) { return load_body(spec, to_device(device)).ptr(); }, py::arg("spec"),
          py::arg("device") = "cpu", R"doc(
The body a SPEC names: "procedural" (built in) or "smpl:PATH.npz" (any SMPL-family model.npz; a
bare PATH.npz too). OSError for a missing file, ValueError for a malformed one.)doc")
      .def("forward", &forward, py::arg("betas"), py::arg("poses"), py::arg("trans"), R"doc(
Posed meshes and joints, differentiable in every input (autograd flows through it).
  betas [B,k] (k <= num_betas; missing coefficients are 0), poses [B,3J] axis-angle in SMPL joint
  order (J = num_joints, or the SMPL layout [B,72] for larger models), trans [B,3]; one dtype.
Returns (vertices [B,V,3], joints [B,J,3]).)doc")
      .def("__call__", &forward, py::arg("betas"), py::arg("poses"), py::arg("trans"))
      .def(
          "to",
          [](std::shared_ptr<BodyModelImpl> self, const py::object& device, const py::object& dtype) {
            move(*self, device, dtype);
            return self;
          },
          py::arg("device") = py::none(), py::arg("dtype") = py::none(), "Moves the model (in place) to a device and/or floating dtype; returns it.")
      .def_property_readonly("faces", &BodyModelImpl::faces, "Triangles [F,3] int64")
      .def_property_readonly("num_vertices", &BodyModelImpl::num_vertices)
      .def_property_readonly("num_joints", &BodyModelImpl::num_joints)
      .def_property_readonly("num_betas", &BodyModelImpl::num_betas)
      .def_property_readonly("parents", &BodyModelImpl::parents, "Parent of each joint (-1 for the root)")
      .def_property_readonly("joint_names", &BodyModelImpl::joint_names)
      .def_property_readonly("kind", &BodyModelImpl::kind)
      .def_property_readonly("device", &BodyModelImpl::device)
      .def("__repr__", [](const BodyModelImpl& b) {
        return "BodyModel(kind='" + b.kind() + "', vertices=" + std::to_string(b.num_vertices()) + ", joints=" + std::to_string(b.num_joints()) +
               ", betas=" + std::to_string(b.num_betas()) + ")";
      });
}

}  // namespace motionspace::python
