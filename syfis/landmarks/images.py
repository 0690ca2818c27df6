"""Streaming view images through a torch DataLoader: decode + preprocess in workers, skip bad files."""

from __future__ import annotations

from pathlib import Path

from syfis.world.views import view_image_path

ViewKey = tuple[str, str, int]

MISSING_IMAGE = "missing image"
CORRUPT_IMAGE = "corrupt image"


class ViewImages:
    """A map-style dataset over views: item i = (i, image tensor or None, problem, file name)."""

    def __init__(self, views_dir: str | Path, views: list[ViewKey], preprocess, draft_size: int | None = None
                 ) -> None:
        self.views_dir = Path(views_dir)
        self.views = views
        self.preprocess = preprocess
        self.draft_size = draft_size

    def __len__(self) -> int:
        return len(self.views)

    def __getitem__(self, i: int):
        from PIL import Image, UnidentifiedImageError

        scan, vp, ix = self.views[i]
        path = view_image_path(self.views_dir, scan, vp, ix)
        if path is None:
            return i, None, MISSING_IMAGE, f"{self.views_dir}/{scan}/{vp}/{ix}.(jpg|png)"
        try:
            with Image.open(path) as img:
                if self.draft_size:
                    # JPEG only: decode at 1/2, 1/4 or 1/8 scale, still at least the model's input size.
                    img.draft("RGB", (self.draft_size, self.draft_size))
                img.load()
                rgb = img.convert("RGB")
            return i, self.preprocess(rgb), "", str(path)
        except (OSError, UnidentifiedImageError, ValueError, SyntaxError) as e:
            return i, None, CORRUPT_IMAGE, f"{path} ({type(e).__name__}: {str(e)[:80]})"


def collate_views(items):
    """Stack the good images; keep (index, reason, name) of the bad ones."""
    import torch

    good = [(i, t) for i, t, _, _ in items if t is not None]
    bad = [(i, reason, name) for i, t, reason, name in items if t is None]
    indices = [i for i, _ in good]
    batch = torch.stack([t for _, t in good]) if good else None
    return indices, batch, bad


def _worker_init(_worker_id: int) -> None:
    import torch

    # Decoding is single-threaded work; extra intra-op threads per worker only oversubscribe the CPU.
    torch.set_num_threads(1)


def image_loader(views_dir: str | Path, views: list[ViewKey], preprocess, *, batch_size: int, workers: int,
                 pin_memory: bool = False, draft_size: int | None = None):
    from torch.utils.data import DataLoader

    dataset = ViewImages(views_dir, views, preprocess, draft_size)
    return DataLoader(dataset, batch_size=batch_size, shuffle=False, num_workers=workers,
                      collate_fn=collate_views, pin_memory=pin_memory,
                      worker_init_fn=_worker_init if workers > 0 else None,
                      prefetch_factor=4 if workers > 0 else None, persistent_workers=False)
