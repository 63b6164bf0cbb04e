"""The calibration's quality as a figure: residual spectrum against the measured one."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .signals import ACCEL_CHANNELS  # noqa: E402
from .simulation import amplitude_spectrum  # noqa: E402


def residual_spectrum_figure(result, path: str) -> str:
    """Amplitude spectra of the measured accelerations and of the fit's residual, per channel
    (log scale: the residual should sit at the sensor's noise floor, with no lines)."""
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True, sharey=True)
    for j, (ax, ch) in enumerate(zip(axes.ravel(), ACCEL_CHANNELS, strict=True)):
        for label, x, color in (("measured", result.measured, "0.6"),
                                ("residual after the fit", result.residual, "C3")):
            f, a = amplitude_spectrum(x[:, j], result.sample_rate_hz)
            ax.semilogy(f, a + 1e-12, color=color, lw=0.7, label=label)
        rms = result.residual_rms_m_per_s2[ch]
        ax.set_title(f"{ch}: residual RMS {rms:.3g} m/s$^2$", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("frequency (Hz)")
    for ax in axes[:, 0]:
        ax.set_ylabel("amplitude (m/s$^2$)")
    axes[0, 0].legend(fontsize=8)
    fitted = ", ".join(f"{n} = {v['value']:.4g}" for n, v in result.fitted.items())
    fig.suptitle(f"twin calibrate: {fitted}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
