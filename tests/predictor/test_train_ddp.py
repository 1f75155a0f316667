"""DDP path of train(): two CPU processes (gloo) started as torchrun would start them."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import torch
import torch.multiprocessing as mp


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _worker(rank: int, world: int, port: int, out: str) -> None:
    os.environ.update(
        {
            "MASTER_ADDR": "127.0.0.1",
            "MASTER_PORT": str(port),
            "WORLD_SIZE": str(world),
            "RANK": str(rank),
            "LOCAL_RANK": str(rank),
        }
    )
    torch.set_num_threads(1)
    import torch.distributed as dist

    from predictor.config import preset
    from predictor.synthetic import SyntheticWindowConfig, SyntheticWindows
    from predictor.train import TrainConfig, train

    data = SyntheticWindows(4, seed=4, config=SyntheticWindowConfig(grid_cells=32))
    run = preset("tiny").with_batch_size(1)
    result = train(data, run, Path(out), TrainConfig(steps=2, tensorboard=False, device="cpu"))
    assert result.model is not None and result.steps == 2
    torch.save(
        {"weights": result.model.state_dict(), "losses": torch.tensor(result.losses)},
        Path(out) / f"rank{rank}.pt",
    )
    dist.barrier()
    dist.destroy_process_group()


def test_two_ranks_train_in_lockstep(tmp_path: Path) -> None:
    from predictor.checkpoint import load_run

    mp.spawn(_worker, args=(2, _free_port(), str(tmp_path)), nprocs=2, join=True)
    r0 = torch.load(tmp_path / "rank0.pt", weights_only=True)
    r1 = torch.load(tmp_path / "rank1.pt", weights_only=True)
    _, model, state = load_run(tmp_path)  # written by rank 0 only
    assert state["step"] == 2
    ckpt = model.state_dict()
    # Each rank trained on its own windows (other losses) ...
    assert not torch.equal(r0["losses"], r1["losses"])
    # ... yet gradients were all-reduced: both hold the same weights, those of the checkpoint.
    for k, v in r0["weights"].items():
        torch.testing.assert_close(v, r1["weights"][k], rtol=0, atol=1e-6)
        assert torch.equal(v, ckpt[k]), k
