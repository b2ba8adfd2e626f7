"""grasplab through the real `tritonclient[http]`: health and metadata, each network on numpy
patches and poses (binary tensors, tritonclient's default, and JSON tensors), the `multigrasp`
model on raw arrays equal to the multipart `/multigrasp`, and the protocol's errors."""

import numpy as np
import pytest
import tritonclient.http as httpclient
from tritonclient.utils import InferenceServerException

from conftest import post_multipart


@pytest.fixture(scope="module")
def client(server):
    return httpclient.InferenceServerClient(url=server.host, network_timeout=120.0, connection_timeout=10.0)


def test_health_and_metadata(client):
    assert client.is_server_live()
    assert client.is_server_ready()
    assert "binary_tensor_data" in client.get_server_metadata()["extensions"]
    for name in ["grasp-depth", "grasp-ir-depth", "multigrasp"]:
        assert client.is_model_ready(name)
    meta = client.get_model_metadata("grasp-ir-depth")
    assert meta["inputs"][0] == {"name": "patches", "datatype": "FP32", "shape": [-1, 2, 224, 224]}
    assert meta["outputs"][0]["name"] == "success"
    assert not client.is_model_ready("no-such-model")


def network_infer(client, name, patches, poses, binary):
    inputs = [httpclient.InferInput("patches", list(patches.shape), "FP32"),
              httpclient.InferInput("poses", list(poses.shape), "FP32")]
    inputs[0].set_data_from_numpy(patches, binary_data=binary)
    inputs[1].set_data_from_numpy(poses, binary_data=binary)
    outputs = [httpclient.InferRequestedOutput("success", binary_data=binary)]
    return client.infer(name, inputs, outputs=outputs).as_numpy("success")


@pytest.mark.parametrize("name,channels", [("grasp-depth", 1), ("grasp-ir-depth", 2)])
def test_networks_binary_and_json(client, name, channels):
    rng = np.random.default_rng(7)
    patches = rng.uniform(0, 255, size=(2, channels, 224, 224)).astype(np.float32)
    poses = np.stack([rng.uniform(20, 200, size=(2, 4)), rng.uniform(20, 200, size=(2, 4)),
                      rng.uniform(0, np.pi, size=(2, 4))], axis=-1).astype(np.float32)
    binary = network_infer(client, name, patches, poses, binary=True)
    assert binary.shape == (2, 4) and binary.dtype == np.float32
    assert np.all((binary >= 0) & (binary <= 1))
    # JSON tensors carry the same numbers (FP32 written as decimal and read back exactly).
    as_json = network_infer(client, name, patches[:1], poses[:1], binary=False)
    np.testing.assert_array_equal(as_json, binary[:1])
    # A patch's scores do not depend on the other patches of the request.
    np.testing.assert_allclose(network_infer(client, name, patches[1:], poses[1:], binary=True), binary[1:], atol=1e-6)


def multigrasp_infer(client, scene, binary=True, **params):
    depth, ir = scene["depth"], scene["ir"]
    ir_type = "UINT16" if ir.dtype == np.uint16 else "UINT8"
    inputs = [httpclient.InferInput("depth", list(depth.shape), "UINT16"),
              httpclient.InferInput("ir", list(ir.shape), ir_type)]
    inputs[0].set_data_from_numpy(depth, binary_data=binary)
    inputs[1].set_data_from_numpy(ir, binary_data=binary)
    parameters = {"fx": scene["fx"], "depth_scale": scene["depth_scale"], **params}
    return client.infer("multigrasp", inputs, parameters=parameters)


def test_multigrasp_on_numpy_equals_the_multipart_answer(client, server, scene):
    want = post_multipart(server.url + "/multigrasp", {
        "depth": scene["depth_png"], "ir": scene["ir_png"],
        "fx": repr(scene["fx"]), "depth_scale": repr(scene["depth_scale"]),
    })["grasps"]
    assert want, "the scene has grasps"
    for binary in (True, False):
        r = multigrasp_infer(client, scene, binary=binary)
        assert r.get_response()["parameters"]["model"] == "grasp-ir-depth"
        x, y, theta = r.as_numpy("x"), r.as_numpy("y"), r.as_numpy("theta")
        score, depth_m, width_m = r.as_numpy("score"), r.as_numpy("depth_m"), r.as_numpy("width_m")
        position, clear = r.as_numpy("position_m"), r.as_numpy("clear")
        assert x.dtype == np.float64 and score.dtype == np.float32 and clear.dtype == np.bool_
        assert len(x) == len(want) and position.shape == (len(want), 3)
        for i, g in enumerate(want):
            assert (x[i], y[i], theta[i]) == (g["x"], g["y"], g["theta"])
            assert np.float32(g["score"]) == score[i]
            assert (depth_m[i], width_m[i]) == (g["depth_m"], g["width_m"])
            assert list(position[i]) == g["position_m"]
            assert bool(clear[i]) == (g["geometry"]["status"] == "clear")
    # Detection options are request parameters.
    assert len(multigrasp_infer(client, scene, top_k=3).as_numpy("x")) == 3


def status_of(call):
    with pytest.raises(InferenceServerException) as e:
        call()
    return e.value.status(), e.value.message()


def test_errors_as_the_protocol_says(client, scene):
    depth = scene["depth"]
    status, message = status_of(lambda: client.get_model_metadata("no-such-model"))
    assert status == "404" and "no-such-model" in message
    wrong = httpclient.InferInput("depth", list(depth.shape), "FP32")
    wrong.set_data_from_numpy(depth.astype(np.float32))
    status, message = status_of(lambda: client.infer("multigrasp", [wrong]))
    assert status == "400" and "input depth" in message and "FP32" in message
    flat = httpclient.InferInput("patches", [1, 1, 224, 224], "FP32")
    flat.set_data_from_numpy(np.zeros((1, 1, 224, 224), np.float32))
    poses = httpclient.InferInput("poses", [1, 2, 2], "FP32")
    poses.set_data_from_numpy(np.zeros((1, 2, 2), np.float32))
    status, message = status_of(lambda: client.infer("grasp-depth", [flat, poses]))
    assert status == "400" and "input poses" in message
    status, message = status_of(lambda: client.infer("no-such-model", [flat]))
    assert status == "404"
