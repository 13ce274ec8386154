"""A short EquiDiff client on Debian's python3-grpcio, using the raw stubs. For numpy arrays in
and out, use the equidiff_client library that the build assembles (docs/python-client.md).

Generate the stubs once (Debian's protoc and grpc_python_plugin):
    protoc -I proto --python_out=OUT --grpc_out=OUT \
        --plugin=protoc-gen-grpc=/usr/bin/grpc_python_plugin proto/equidiff/v1/equidiff.proto
then:
    PYTHONPATH=OUT /usr/bin/python3 client/python/equidiff_example.py --address 127.0.0.1:50051 \
        --scene examples/scenes/us101-test-0.json
"""
import argparse
import json

import grpc

from equidiff.v1 import equidiff_pb2, equidiff_pb2_grpc


def request_from_scene(scene, samples=20, seed=1, ddim_steps=0):
    req = equidiff_pb2.PredictRequest(samples_per_target=samples, seed=seed, return_samples=True,
                                      target_ids=scene.get("target_ids", []))
    for agent in scene["agents"]:
        a = req.agents.add(id=str(agent["id"]))
        for x, y in agent["history"]:
            a.history.add(x=x, y=y)
    if ddim_steps:
        req.sampler = equidiff_pb2.SAMPLER_DDIM
        req.ddim_steps = ddim_steps
    return req


def predict(address, scene, samples=20, seed=1, ddim_steps=0, timeout=30.0):
    with grpc.insecure_channel(address) as channel:
        stub = equidiff_pb2_grpc.EquiDiffStub(channel)
        return stub.Predict(request_from_scene(scene, samples, seed, ddim_steps), timeout=timeout)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--address", default="127.0.0.1:50051")
    ap.add_argument("--scene", required=True)
    ap.add_argument("--samples", type=int, default=20)
    ap.add_argument("--ddim_steps", type=int, default=0, help="0: DDPM-200")
    a = ap.parse_args()
    with open(a.scene) as f:
        scene = json.load(f)
    reply = predict(a.address, scene, a.samples, ddim_steps=a.ddim_steps)
    for target in reply.targets:
        print(f"target {target.id}: {len(target.samples)} samples, {target.num_neighbours} neighbours")
        for step in target.steps[4::5]:
            print(f"  t={step.t:.1f} s  mean=({step.mean.x:.2f}, {step.mean.y:.2f})  "
                  f"95% ellipse {step.ellipse95.semi_major:.2f} x {step.ellipse95.semi_minor:.2f} m  "
                  f"along/cross sd {step.along_track_std:.2f}/{step.cross_track_std:.2f} m")
    t = reply.timings
    print(f"queue {t.queue_ms:.1f} ms, context {t.context_ms:.1f} ms, diffusion {t.diffusion_ms:.1f} ms; {reply.model_version}")


if __name__ == "__main__":
    main()
