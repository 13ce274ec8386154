"""Device selection and data-parallel set-up for the trainer (docs/training-at-scale.md).

Under torchrun (RANK / WORLD_SIZE / LOCAL_RANK in the environment) the trainer joins a process
group: gloo on the CPU, NCCL on CUDA. Every rank draws the same global batch, diffusion steps and
noise from the same seeded generator and trains on its contiguous shard of it; DDP averages the
gradients, so with equal shards the update is the one a single process makes on the whole batch.
"""
import os
import sys
import threading
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass
class Runtime:
    device: torch.device
    rank: int = 0
    world: int = 1
    precision: str = "fp32"

    @property
    def is_main(self):
        return self.rank == 0

    @property
    def distributed(self):
        return self.world > 1

    def shard(self, batch_size):
        """Rows of the global batch this rank trains on."""
        if batch_size % self.world:
            raise ValueError(f"batch {batch_size} does not split into {self.world} equal shards: "
                             f"make it a multiple of the number of processes")
        per = batch_size // self.world
        return slice(self.rank * per, (self.rank + 1) * per)

    def autocast(self):
        """bf16 autocast of the forward pass, or a no-op context for fp32."""
        enabled = self.precision == "bf16"
        return torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=enabled)


def pick_device(choice, local_rank=0):
    """choice: auto (CUDA when present), cpu or cuda."""
    if choice not in ("auto", "cpu", "cuda"):
        raise ValueError(f"--device must be auto, cpu or cuda, got {choice!r}")
    if choice == "cuda" and not torch.cuda.is_available():
        raise RuntimeError("--device cuda: no CUDA device is available to this PyTorch "
                           f"(torch {torch.__version__}, built with CUDA {torch.version.cuda})")
    if choice == "cuda" or (choice == "auto" and torch.cuda.is_available()):
        return torch.device("cuda", local_rank % torch.cuda.device_count())
    return torch.device("cpu")


def pick_precision(choice, device):
    """choice: auto (bf16 on CUDA, fp32 on the CPU), fp32 or bf16 (CUDA only)."""
    if choice not in ("auto", "fp32", "bf16"):
        raise ValueError(f"--precision must be auto, fp32 or bf16, got {choice!r}")
    if choice == "auto":
        return "bf16" if device.type == "cuda" else "fp32"
    if choice == "bf16" and device.type != "cuda":
        # PyTorch 1.13's CPU autocast leaves layer_norm out of its fp32 list, so a bf16
        # activation meets the fp32 LayerNorm weights and the step fails.
        raise ValueError("--precision bf16 needs --device cuda (bf16 autocast is used on CUDA only)")
    return choice


def start(device_choice, precision_choice):
    """-> Runtime; joins the process group when launched by torchrun with more than one process."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    device = pick_device(device_choice, local_rank)
    if device.type == "cuda":
        torch.cuda.set_device(device)
    if world > 1:
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo", rank=rank, world_size=world)
    return Runtime(device, rank, world, pick_precision(precision_choice, device))


def wrap(module, rt):
    """DDP around the module when there are several processes (gradients averaged over ranks)."""
    if not rt.distributed:
        return module
    ids = [rt.device.index] if rt.device.type == "cuda" else None
    return torch.nn.parallel.DistributedDataParallel(module, device_ids=ids)


def mean_over_ranks(value, rt):
    """Average of a float over the ranks (for logging); every rank must call it."""
    if not rt.distributed:
        return value
    t = torch.tensor([value], dtype=torch.float64, device=rt.device)
    dist.all_reduce(t)
    return float(t.item()) / rt.world


def barrier(rt):
    if rt.distributed:
        dist.barrier()


# How long leaving the process group may take before the rank gives up on it.
LEAVE_TIMEOUT_S = 60


def stop(rt):
    """Leaves the process group and ends the process (when distributed): every rank is done.

    destroy_process_group() and interpreter shutdown after a gloo group hang with a small
    probability (pytorch/pytorch#75097): a CI run's two-process test rank printed "done" and
    then never exited. So the ranks meet at a barrier first, the destroy runs with a time
    limit, and the process exits with os._exit(0) once its output is flushed: nothing is left
    to do, and torchrun sees every rank end."""
    if not rt.distributed:
        return
    dist.barrier()
    leaving = threading.Thread(target=dist.destroy_process_group, daemon=True)
    leaving.start()
    leaving.join(LEAVE_TIMEOUT_S)
    if leaving.is_alive():
        print(f"rank {rt.rank}: destroy_process_group did not return within {LEAVE_TIMEOUT_S} s; exiting anyway",
              file=sys.stderr)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)
