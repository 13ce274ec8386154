"""Model configuration: every number the forward pass needs, stored in the weights file's
metadata so that the C++ engine builds exactly the model that was trained."""
import dataclasses
import json

FORMAT_VERSION = 1

# Variants (docs/model.md#variants): the full model and the paper's two ablations.
VARIANTS = ("equidiff", "equidiff-ctx", "equidiff-eq")
# What the diffusion runs on (docs/model.md#parameterisation): plain future offsets, or the residual of each
# offset over the last history offset (constant velocity).
PARAMETERISATIONS = ("offsets", "cv_residual")
GAT_EDGE_FEATURES = 5


@dataclasses.dataclass
class ModelConfig:
    variant: str = "equidiff"
    hidden_dim: int = 128         # D: GRU / GAT / step-embedding width
    channels: int = 128           # C: vector channels in the denoiser
    blocks: int = 4               # L
    heads: int = 4                # H: attention heads in each block
    gat_heads: int = 4            # P
    history_len: int = 15         # T_h positions
    future_len: int = 25          # T_f positions
    max_neighbours: int = 32      # N_max
    neighbour_radius: float = 50.0
    dt: float = 0.2               # seconds between points
    diffusion_steps: int = 200    # K
    beta_start: float = 1e-4
    beta_end: float = 5e-2
    length_scale: float = 10.0    # metres, for neighbour positions
    offset_scale: float = 2.0     # metres, for history offsets (target and neighbours)
    future_scale: float = 2.0     # metres, for the diffused quantity
    speed_scale: float = 15.0     # m/s, GRU speed input
    parameterisation: str = "offsets"
    norm_eps: float = 0.1         # ε_n of the safe norm in VNLayerNorm (normalised units)
    layernorm_eps: float = 1e-5   # ε inside the scalar LayerNorm
    vnrelu_eps: float = 1e-6
    min_speed: float = 0.1        # m/s below which the turning angle is 0
    step_embed_dim: int = 64
    # Invariant geometry on the GAT's edges (docs/model.md#gat-edge-geometry): 0 = the paper's GAT, whose nodes carry
    # only speed and turning history, so it cannot tell a leader 10 m ahead from a follower 40 m
    # behind; GAT_EDGE_FEATURES = distance, longitudinal and lateral offset, relative velocity.
    gat_edges: int = 0
    gat_heading_eps: float = 1.0  # metres: safe norm of the target's 1 s displacement (heading)

    def validate(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {self.variant!r}")
        if self.parameterisation not in PARAMETERISATIONS:
            raise ValueError(f"parameterisation must be one of {PARAMETERISATIONS}")
        if self.channels % self.heads:
            raise ValueError("channels must be divisible by heads")
        if self.gat_edges not in (0, GAT_EDGE_FEATURES):
            raise ValueError(f"gat_edges must be 0 or {GAT_EDGE_FEATURES}")
        if self.gat_edges and self.variant == "equidiff-ctx":
            raise ValueError("gat_edges needs the GAT (variant equidiff-ctx has none)")
        if self.gat_edges and self.history_len < 6:
            raise ValueError("gat_edges needs history_len >= 6 (the heading is the last 1 s)")
        if self.step_embed_dim % 2:
            raise ValueError("step_embed_dim must be even")
        return self

    @property
    def history_offsets(self):
        return self.history_len - 1

    def to_json(self):
        return json.dumps(dataclasses.asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text):
        fields = {f.name for f in dataclasses.fields(cls)}
        data = json.loads(text)
        unknown = set(data) - fields
        if unknown:
            raise ValueError(f"unknown config keys: {sorted(unknown)}")
        return cls(**data).validate()
