"""``mmphase learned``: train (or fine-tune) the learned baselines (velocity network, milliEgo)."""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

from mmphase.cli.common import (
    check_outputs,
    finite_float,
    input_path,
    int_range,
    output_path,
    positive_int,
    seed_int,
)

DESCRIPTION = """\
The learned baselines (need pip install 'mmphase[learned]'): --arch learned (default), the
velocity network of `estimate --method learned` (range-Doppler-azimuth cubes in, v_x, v_y
and their stds out); --arch milliego, the milliEgo reproduction of `estimate --method
milliego` (TI-demo-like point clouds as depth images + IMU, relative pose out).

train: fit the network on a campaign (a directory of run directories as `mmphase simulate
DIR` writes: adc_data.bin, radar.cfg, groundtruth.csv, imu.csv), holding out whole runs
for validation. Writes MODEL (.npz), MODEL's stem + .card.json and .card.md (the model
card: data, waveforms, scenes, epochs, validation error) and .loss.png (the loss curve).
With --init MODEL it fine-tunes an existing model (e.g. the shipped one) instead.
Each run's inputs are computed once (--arch learned its cubes, --arch milliego its point
clouds; milliego's runs also need groundtruth.tum); --cache DIR keeps them in DIR for a
later training (default: a temporary directory, removed when the command ends); a training
never writes into CAMPAIGN (a run's own cube-<key>.npz or points-<key>.npz, as
learned_campaign.py wide and milliego_campaign.py write them, is read, so a run whose
adc_data.bin was deleted still trains). It writes a checkpoint after every epoch (MODEL's
stem + .ckpt and .json): --resume continues an interrupted training from it; --time-limit
MIN starts no epoch after MIN minutes. With --arch learned, runs written into CAMPAIGN
while it trains join the training set at the next epoch (a campaign still being generated
can be trained on)."""

EPILOG = """\
examples:
  mmphase learned train campaign/ --out model.npz
  mmphase learned train campaign/ --out model.npz --resume
  mmphase learned train campaign/ --out model.npz --cache ~/.cache/mmphase-cubes
  mmphase learned train campaign/ --arch milliego --out milliego.npz
  mmphase learned train site/ --init model.npz --epochs 10 --out tuned.npz
  mmphase estimate rec/ --method learned --model tuned.npz --out est.csv
"""


FLAGS = {"init_model": "--init"}
"""Library parameters worded as this command's flags in its error messages."""


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "learned",
        help="train or fine-tune the learned baselines (velocity network, milliEgo)",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="learned_command", metavar="SUBCOMMAND", required=True)
    t = sub.add_parser(
        "train",
        help="train on a campaign of recordings with truth",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    t.add_argument(
        "campaign", type=input_path, metavar="CAMPAIGN", help="directory of run directories"
    )
    t.add_argument(
        "--out",
        "-o",
        type=output_path,
        required=True,
        metavar="MODEL",
        help="model file to write (.npz)",
    )
    t.add_argument(
        "--init",
        type=input_path,
        default=None,
        metavar="MODEL",
        help="start from this model (fine-tuning)",
    )
    t.add_argument(
        "--arch",
        choices=("learned", "milliego"),
        default="learned",
        help="which network (default: learned, the velocity network)",
    )
    t.add_argument("--resume", action="store_true", help="continue from MODEL's checkpoint")
    t.add_argument(
        "--time-limit",
        type=finite_float(0, 1e6, min_exclusive=True),
        default=None,
        metavar="MIN",
        help="start no epoch after MIN minutes (the model so far is written)",
    )
    t.add_argument(
        "--cache",
        type=output_path,
        default=None,
        metavar="DIR",
        help="keep the runs' cubes (milliego: point clouds) in DIR (default: a temporary dir)",
    )
    t.add_argument(
        "--epochs", type=positive_int, default=None, help="epochs (default: 8; milliego 30)"
    )
    t.add_argument(
        "--steps-per-epoch",
        type=positive_int,
        default=None,
        metavar="N",
        help="batches per epoch (default: training frames / (seq-len x batch))",
    )
    t.add_argument(
        "--batch",
        type=positive_int,
        default=None,
        help="frames per batch (default: 64); milliego: windows (default: 16)",
    )
    t.add_argument(
        "--lr",
        type=finite_float(0, 1, min_exclusive=True),
        default=None,
        help="learning rate (default: 2e-3; milliego 1e-3)",
    )
    t.add_argument(
        "--val-fraction",
        type=finite_float(0, 1, max_exclusive=True),
        default=None,
        metavar="F",
        help="fraction of runs held out for validation (default: 0.1; milliego 0.2)",
    )
    t.add_argument("--seed", type=seed_int, default=0, help="random seed (default: 0)")
    _add_milliego_options(t)
    t.add_argument("--quiet", "-q", action="store_true", help="no progress bars or summary")
    t.set_defaults(run=run)


def _add_milliego_options(t: argparse.ArgumentParser) -> None:
    """The options of ``learned train`` that only the milliEgo reproduction takes."""
    t.add_argument(
        "--seq-len",
        type=int_range(1),
        default=None,
        metavar="L",
        help="milliego: pairs per training window (default: 4)",
    )
    t.add_argument(
        "--depth-range",
        type=finite_float(1, 100),
        default=None,
        metavar="M",
        help="milliego: the depth image's range in m (default: the authors' 10)",
    )
    t.add_argument(
        "--no-imu", action="store_true", help="milliego: ignore the runs' imu.csv (radar only)"
    )


def _setup(args: argparse.Namespace):
    """The :class:`~mmphase.learned.card.TrainSetup` of the command line, its outputs checked."""
    from mmphase.learned.campaign import check_setup
    from mmphase.learned.options import TrainOptions, TrainSetup

    setup = TrainSetup(
        campaign=args.campaign,
        out=args.out,
        init=args.init,
        options=TrainOptions(
            epochs=_given(args.epochs, 30),
            seq_len=_given(args.seq_len, 4),
            batch=_given(args.batch, 16),
            learning_rate=_given(args.lr, 1e-3),
            seed=args.seed,
            steps_per_epoch=args.steps_per_epoch,
        ),
        val_fraction=_given(args.val_fraction, 0.2),
        use_imu=not args.no_imu,
        resume=args.resume,
        time_limit_min=args.time_limit,
        cache_dir=_cache_dir(args),
        depth_range_m=args.depth_range,
    )
    _check_model_outputs(args, check_setup(setup))
    return setup


def _given(value, default):
    return default if value is None else value


def _vel_setup(args: argparse.Namespace):
    """The :class:`~mmphase.learned.velnet_campaign.VelSetup` of the command line, checked."""
    from mmphase.errors import ConfigError
    from mmphase.learned.card import model_outputs
    from mmphase.learned.options import VelTrainOptions
    from mmphase.learned.velnet_campaign import VelSetup

    if args.no_imu or args.seq_len is not None or args.depth_range is not None:
        raise ConfigError("--no-imu, --seq-len and --depth-range need --arch milliego")
    if args.out.suffix.lower() != ".npz":
        raise ConfigError(f"{args.out}: the model file must end in .npz")
    if not args.campaign.is_dir():
        raise ConfigError(f"{args.campaign}: not a directory (a campaign of run directories)")
    if args.init is not None and not args.init.is_file():
        from mmphase.errors import MmphaseError

        raise MmphaseError(
            f"init_model {args.init}: not found (a model file of mmphase learned train)"
        )
    setup = VelSetup(
        campaign=args.campaign,
        out=args.out,
        init=args.init,
        options=VelTrainOptions(
            epochs=_given(args.epochs, 8),
            batch=_given(args.batch, 64),
            learning_rate=_given(args.lr, 2e-3),
            seed=args.seed,
            steps_per_epoch=args.steps_per_epoch,
        ),
        val_fraction=_given(args.val_fraction, 0.1),
        resume=args.resume,
        time_limit_min=args.time_limit,
        cache_dir=_cache_dir(args),
    )
    _check_model_outputs(args, model_outputs(args.out))
    return setup


def _check_model_outputs(args: argparse.Namespace, outputs: dict[str, Path]) -> None:
    """The files a training writes (``outputs``: the model's four, and its checkpoint)
    checked against each other and the inputs before any work."""
    from mmphase.learned.card import checkpoint_path

    ckpt = checkpoint_path(args.out)
    check_outputs(
        args,
        [
            ("--out", args.out),
            ("--out's model card", outputs["card_json"]),
            ("--out's model card", outputs["card_md"]),
            ("--out's loss figure", outputs["loss_png"]),
            ("--out's checkpoint", ckpt),
            ("--out's checkpoint", ckpt.with_suffix(".json")),
        ],
        [("CAMPAIGN", args.campaign), ("--init", args.init)],
    )


def _cache_dir(args: argparse.Namespace):
    """``--cache DIR``, checked: a directory (made if missing) outside CAMPAIGN."""
    from mmphase.errors import ConfigError

    if args.cache is None:
        return None
    cache, campaign = args.cache.resolve(), args.campaign.resolve()
    if cache == campaign or campaign in cache.parents:
        raise ConfigError(f"--cache {args.cache}: inside CAMPAIGN (an input is never written)")
    if cache.exists() and not cache.is_dir():
        raise ConfigError(f"--cache {args.cache}: not a directory")
    return args.cache


@contextlib.contextmanager
def _cache_in_place(setup):
    """``setup`` with its cache directory made (``--cache DIR``) or, without one, a
    temporary directory removed however the command ends."""
    import dataclasses
    import tempfile

    from mmphase.errors import MmphaseError

    with tempfile.TemporaryDirectory(prefix="mmphase-cache-") as tmp:
        if setup.cache_dir is None:
            setup = dataclasses.replace(setup, cache_dir=Path(tmp))
        else:
            try:
                setup.cache_dir.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise MmphaseError(f"--cache {setup.cache_dir}: {exc.strerror}") from None
        yield setup


def _run_velnet(args: argparse.Namespace) -> int:
    setup = _vel_setup(args)
    from mmphase.learned import require_extra

    require_extra()
    from mmphase.learned.velnet_campaign import train_velnet_campaign

    with _cache_in_place(setup) as setup:
        card, outputs = train_velnet_campaign(setup, progress=not args.quiet)
    if not args.quiet:
        d, r = card["data"], card["result"]
        print(
            f"learned train: {d['n_train_runs']} training / {d['n_val_runs']} validation runs, "
            f"{setup.options.epochs} epochs in {r['train_seconds']:.0f} s; kept epoch "
            f"{r['best_epoch']}, validation MAE v_x {r.get('val_mae_mps', float('nan')):.4f}, "
            f"v_y {r.get('val_vy_mae_mps', float('nan')):.4f} m/s; wrote {outputs['model']}, "
            f"{outputs['card_md'].name}, {outputs['loss_png'].name}",
            file=sys.stderr,
        )
    return 0


def run(args: argparse.Namespace) -> int:
    if args.arch == "learned":
        return _run_velnet(args)
    setup = _setup(args)
    from mmphase.learned import require_extra

    require_extra()
    from mmphase.learned.campaign import train_campaign
    from mmphase.learned.card import number_text

    with _cache_in_place(setup) as setup:
        trained = train_campaign(setup, progress=not args.quiet)
    if not args.quiet:
        result, outputs, rec = trained.record.result, trained.outputs, trained.record
        print(
            f"learned train: {len(rec.train_runs)} training / {len(rec.val_runs)} validation "
            f"runs, {setup.options.epochs} epochs in {result.seconds:.0f} s; kept epoch "
            f"{result.best_epoch}, validation MAE v_x {number_text(result.best_val_mae_mps)}, "
            f"v_y {number_text(result.best_val_vy_mae_mps)} m/s; wrote {outputs['model']}, "
            f"{outputs['card_md'].name}, {outputs['loss_png'].name}",
            file=sys.stderr,
        )
    return 0
