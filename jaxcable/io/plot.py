"""Matplotlib figures (the only module that imports matplotlib).  Each function writes one PNG."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .files import write_atomically  # noqa: E402

__all__ = [
    "figure_bytes",
    "save_figure",
    "plot_mode_shapes",
    "frequency_tension_png",
    "MAX_SHAPE_PANELS",
    "tension_sweep_png",
    "convergence_png",
    "calibration_png",
    "response_png",
    "stabilisation_png",
]

_KIND_COLOURS = {0: "tab:blue", 1: "tab:red"}  # symmetric, antisymmetric


def figure_bytes(fig) -> bytes:
    """PNG bytes of ``fig`` (then closed)."""
    buffer = io.BytesIO()
    try:
        fig.savefig(buffer, format="png", dpi=120)
    finally:
        plt.close(fig)
    return buffer.getvalue()


def save_figure(fig, path: str) -> None:
    """Write ``fig`` to ``path`` atomically."""
    write_atomically({path: figure_bytes(fig)})


#: `plot_mode_shapes` draws one panel per tension up to this many; beyond, frequency against tension.
MAX_SHAPE_PANELS = 4


def _legend_outside(ax, x: float = 1.01) -> None:
    """A legend to the right of the axes (its left edge at ``x`` axes widths; beyond a twin axis's labels
    use more), never over the data; one entry per label."""
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    ax.legend(unique.values(), unique.keys(), fontsize=7, loc="upper left", bbox_to_anchor=(x, 1.0),
              borderaxespad=0.0)


def plot_mode_shapes(results: list[dict], path: str, title: str = "", measured=None) -> None:
    """The modes of `jaxcable modes`: for up to `MAX_SHAPE_PANELS` tensions one row each with the mode
    shapes from support to support and the sag profile -- in 3-D two views, the in-plane family seen from
    the side (normal displacement) and the out-of-plane family seen from above (lateral displacement z);
    for more tensions, frequency against load-cell tension (`frequency_tension_png`).

    ``results``: dicts with ``tension_n``, joint ``x_m`` and ``y_m`` ``(n + 1,)``, ``shapes``
    ``(count, n + 1)``, ``frequency_hz`` and ``kind`` ``(count,)``, optionally ``continuum`` (see
    `theory.continuum_curves`, one row per result) and, in 3-D, ``out_of_plane``: a dict with ``x_m``,
    ``shapes`` (lateral displacement, unit peak), ``frequency_hz`` and ``kind``; ``measured``: `ModalData`
    to overlay, or None.
    """
    if len(results) > MAX_SHAPE_PANELS:
        write_atomically({path: frequency_tension_png(results, title, measured)})
        return
    three_d = any("out_of_plane" in r for r in results)
    columns = 2 if three_d else 1
    fig, axes = plt.subplots(len(results), columns, figsize=(8.5 * columns, 2.5 * len(results) + 0.9),
                             squeeze=False)
    for row, res in zip(axes, results, strict=True):
        ax = row[0]
        x = np.asarray(res["x_m"])
        for j, (shape, freq, kind) in enumerate(zip(res["shapes"], res["frequency_hz"], res["kind"], strict=True)):
            ax.plot(x, shape, marker=".", ms=3, lw=1.2, label=f"mode {j + 1}: {freq:.3f} Hz, {kind}")
        ax.axhline(0.0, color="0.6", lw=0.5)
        ax.set_title(f"load-cell tension {res['tension_n']:g} N" + (", in-plane modes (side view)" if three_d else ""),
                     fontsize=9)
        ax.set_ylabel("normal displacement [-]\n(unit peak)", fontsize=8)
        ax.set_xlim(x[0], x[-1])
        sag = ax.twinx()
        sag.plot(x, 1e3 * np.asarray(res["y_m"]), color="0.45", lw=2.0, ls="--", label="sag profile")
        sag.set_ylabel("sag profile y [mm]", fontsize=8, color="0.35")
        handles, labels = ax.get_legend_handles_labels()
        more_handles, more_labels = sag.get_legend_handles_labels()
        ax.legend(handles + more_handles, labels + more_labels, fontsize=7, loc="upper left",
                  bbox_to_anchor=(1.12, 1.0), borderaxespad=0.0)
        if three_d:
            _out_of_plane_panel(row[1], res)
    for ax in axes[-1]:
        ax.set_xlabel("x along the span [m] (supports at the ends)")
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def _out_of_plane_panel(ax, res: dict) -> None:
    """The out-of-plane modes of one tension seen from above: lateral displacement z against x."""
    family = res.get("out_of_plane")
    if family is None:
        ax.set_axis_off()
        return
    x = np.asarray(family["x_m"])
    for j, (shape, freq, kind) in enumerate(zip(family["shapes"], family["frequency_hz"], family["kind"],
                                                strict=True)):
        ax.plot(x, shape, marker="+", ms=4, lw=1.2, ls="--",
                label=f"mode {j + 1}: {freq:.3f} Hz, {kind.replace('out_of_plane_', '')}")
    ax.axhline(0.0, color="0.6", lw=0.5)
    ax.set_title(f"load-cell tension {res['tension_n']:g} N, out-of-plane modes (seen from above)", fontsize=9)
    ax.set_ylabel("lateral displacement z [-]\n(unit peak)", fontsize=8)
    ax.set_xlim(x[0], x[-1])
    _legend_outside(ax)


def frequency_tension_png(results: list[dict], title: str = "", measured=None) -> bytes:
    """Frequency against load-cell tension for many tensions: the model's modes (coloured by symmetry),
    the continuum theory when given, and measured points."""
    fig, ax = plt.subplots(figsize=(8.5, 5))
    tension = np.asarray([r["tension_n"] for r in results])
    order = np.argsort(tension)
    frequency = np.asarray([r["frequency_hz"] for r in results], dtype=float)[order]
    kinds = np.asarray([r["kind"] for r in results], dtype=object)[order]
    tension = tension[order]
    for j in range(frequency.shape[1]):
        ax.plot(tension, frequency[:, j], color="0.75", lw=0.8, zorder=1)
    in_plane = "in-plane " if all("out_of_plane" in r for r in results) else ""
    for kind, colour in (("symmetric", "tab:blue"), ("antisymmetric", "tab:red")):
        mask = kinds == kind
        if mask.any():
            ax.plot(np.broadcast_to(tension[:, None], mask.shape)[mask], frequency[mask], "o", ms=4, color=colour,
                    label=f"model, {in_plane}{kind}", zorder=3)
    if all("continuum" in r for r in results):
        curves = [results[i]["continuum"] for i in order]
        for key, colour, label in (("symmetric_hz", "tab:blue", "Irvine (symmetric)"),
                                   ("antisymmetric_hz", "tab:red", "taut string (antisymmetric)")):
            values = np.asarray([c[key] for c in curves])
            for j in range(values.shape[1]):
                ax.plot(tension, values[:, j], color=colour, ls=":", lw=1.0, label=label)
    if all("out_of_plane" in r for r in results):
        lateral = np.asarray([results[i]["out_of_plane"]["frequency_hz"] for i in order], dtype=float)
        for j in range(lateral.shape[1]):
            ax.plot(tension, lateral[:, j], color="tab:green", lw=0.8, ls="--", zorder=2,
                    label="model, out-of-plane (not raised by sag)")
        ax.plot(np.broadcast_to(tension[:, None], lateral.shape), lateral, "+", ms=5, color="tab:green", zorder=3)
        frequency = np.concatenate([frequency, lateral], axis=1)
    if measured is not None:
        ax.plot(measured.tension_n, measured.measured_hz, "ks", ms=5, mfc="none", label="measured")
    ax.set_xlabel("load-cell tension [N]")
    ax.set_ylabel("frequency [Hz]")
    _frequency_limits(ax, frequency)
    ax.grid(alpha=0.3)
    _legend_outside(ax)
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return figure_bytes(fig)


def _frequency_limits(ax, frequency_hz) -> None:
    """A frequency axis from 0 to just above the highest finite value; when there is none (every
    configuration failed), say so on the axes instead."""
    finite = np.asarray(frequency_hz, dtype=float)
    finite = finite[np.isfinite(finite)]
    if finite.size:
        ax.set_ylim(0, finite.max() * 1.05)
    else:
        ax.text(0.5, 0.5, "no mode was resolved in any configuration\n(see the reasons in the CSV and JSON)",
                transform=ax.transAxes, ha="center", va="center", color="tab:red")


def tension_sweep_png(figure: dict) -> bytes:
    """Tracked frequencies against tension, coloured by symmetry and named at their right end, with the
    continuum theory (Irvine for symmetric, taut string for antisymmetric modes, at the model's H) and
    measured points; the legend sits beside the axes, one entry per kind of line."""
    fig, ax = plt.subplots(figsize=(9, 5))
    t = figure["tension_n"]
    kind_names = {0: "symmetric", 1: "antisymmetric"}
    for j, name in enumerate(figure["names"]):
        kind = int(figure["kind"][j])
        colour = _KIND_COLOURS.get(kind, "k")
        ax.plot(t, figure["frequency_hz"][:, j], color=colour, lw=1.6, label=f"model, {kind_names.get(kind, '?')}")
        ax.annotate(name.replace("antisymmetric_", "A").replace("symmetric_", "S"),
                    (t[-1], figure["frequency_hz"][-1, j]), xytext=(3, 0), textcoords="offset points",
                    fontsize=7, color=colour, va="center")
    theory = figure["continuum"]
    if theory is not None:
        for key, colour, label in (("symmetric_hz", "tab:blue", "Irvine (symmetric, no bending)"),
                                   ("antisymmetric_hz", "tab:red", "taut string (antisymmetric)")):
            curves = theory[key]
            for j in range(curves.shape[1]):
                ax.plot(t, curves[:, j], color=colour, ls=":", lw=1.0, label=label)
    measured = figure["measured"]
    if measured is not None:
        ax.plot(measured.tension_n, measured.measured_hz, "ko", ms=5, mfc="none", label=f"measured ({measured.source})")
    ax.set_xlabel("load-cell tension [N]")
    ax.set_ylabel("frequency [Hz]")
    _frequency_limits(ax, figure["frequency_hz"])
    ax.grid(alpha=0.3)
    _legend_outside(ax)
    if figure.get("title"):
        ax.set_title(figure["title"], fontsize=9)
    fig.tight_layout()
    return figure_bytes(fig)


def convergence_png(study, accuracy: float, title: str = "") -> bytes:
    """Relative frequency error and sensitivity error against the segment count (log-log), the requested
    ``accuracy`` as a line; ``title`` states the parameters."""
    panels = 2 if np.any(np.isfinite(study.sensitivity)) else 1
    fig, axes = plt.subplots(1, panels, figsize=(5.5 * panels, 4.2), squeeze=False)
    n = study.segment_count
    ax = axes[0, 0]
    for j in range(study.frequency_hz.shape[1]):
        ax.loglog(n, study.relative_error[:, j], "o-", ms=4,
                  label=f"mode {j + 1} ({study.extrapolated_hz[j]:.4g} Hz, p = {study.order[j]:.2f})")
    lateral = getattr(study, "out_of_plane", None)
    if lateral is not None:  # a 3-D study: the out-of-plane family dashed, in the same colours
        for j in range(lateral.frequency_hz.shape[1]):
            ax.loglog(n, lateral.relative_error[:, j], "+--", ms=6, color=f"C{j}",
                      label=f"out-of-plane mode {j + 1} ({lateral.extrapolated_hz[j]:.4g} Hz, "
                            f"p = {lateral.order[j]:.2f})")
    ax.axhline(accuracy, color="0.5", ls="--", lw=0.8, label=f"accuracy {accuracy:g}")
    ax.set_xlabel("segments n")
    ax.set_ylabel("|f_n - f_inf| / f_inf")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, which="both")
    if panels == 2:
        ax = axes[0, 1]
        limit = study.extrapolated_sensitivity
        for p, name in enumerate(("dT", "dEI", "dEA")):
            err = np.abs(study.sensitivity[p] - limit[p]) / np.abs(limit[p])
            ax.loglog(n, err[:, 0], "o-", ms=4, label=f"mode 1 d f / {name[1:]}")
        ax.set_xlabel("segments n")
        ax.set_ylabel("relative sensitivity error")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3, which="both")
    if title:  # wrapped: one panel is narrower than the parameters' line
        fig.suptitle(title, fontsize=9, wrap=True)
    fig.tight_layout()
    return figure_bytes(fig)


def calibration_png(data, fit: dict, outlier=None, title: str = "") -> bytes:
    """Frequency and damping ratio against tension: measured, calibrated model (fitted, hold-out and
    outlier modes marked apart) and the paper's simulation where the data carry it; series without a
    finite value are left out, the legend sits beside the axes."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6))
    held = np.asarray(fit["holdout"])
    outlier = np.zeros_like(held) if outlier is None else np.asarray(outlier)
    # a fitted mode whose damping ratio was predicted, not fitted, is a hold-out in the damping panel only
    # (an outlier set stays an outlier in both panels)
    damping_held = np.asarray(fit.get("damping_holdout", np.zeros(held.shape, dtype=bool))) & ~held & ~outlier
    family = np.asarray(fit.get("family", np.zeros(held.shape, dtype=int)))
    # a 3-D fit marks the family each fitted mode matched: in-plane crosses, out-of-plane pluses
    fitted = (((~held) & (family == 0), "bx", "calibrated model (fitted, in-plane)"),
              ((~held) & (family == 1), "g+", "calibrated model (fitted, out-of-plane)")) if (family == 1).any() \
        else ((~held, "bx", "calibrated model (fitted)"),)
    series = (
        ("measured_hz", "measured_damping_ratio", data, "ko", "measured", None),
        *(("model_hz", "model_damping_ratio", fit, style, label, mask) for mask, style, label in fitted),
        ("model_hz", "model_damping_ratio", fit, "D", "calibrated model (hold-out)", held & ~outlier),
        ("model_hz", "model_damping_ratio", fit, "s", "calibrated model (outlier set)", outlier),
        ("paper_hz", "paper_damping_ratio", data, "r^", "paper's simulation", None),
    )
    for f_key, z_key, source, style, label, mask in series:
        f = np.asarray(source[f_key] if isinstance(source, dict) else getattr(source, f_key), dtype=float)
        z = np.asarray(source[z_key] if isinstance(source, dict) else getattr(source, z_key), dtype=float)
        t = data.tension_n
        keep = np.ones_like(t, dtype=bool) if mask is None else mask
        kwargs = {"mfc": "none", "ms": 7} if style in ("ko", "D", "s") else {"ms": 8 if style == "g+" else 6}
        if style in ("D", "s"):
            kwargs["color"] = "tab:orange" if style == "D" else "tab:purple"
        keep_z = keep
        if source is fit and style != "s":  # in the damping panel a damping hold-out is drawn as a hold-out
            keep_z = keep | damping_held if style == "D" else keep & ~damping_held
        for ax, values, log, shown in ((axes[0], f, False, keep), (axes[1], z, True, keep_z)):
            shown = shown & np.isfinite(values)
            if shown.any():
                (ax.semilogy if log else ax.plot)(t[shown], values[shown], style, label=label, **kwargs)
    axes[0].set_ylabel("frequency [Hz]")
    axes[1].set_ylabel("damping ratio [-]")
    for ax in axes:
        ax.set_xlabel("load-cell tension [N]")
        ax.grid(alpha=0.3, which="both")
    _legend_outside(axes[1])
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return figure_bytes(fig)


def response_png(out: dict, title: str = "") -> bytes:
    """Time response (``simulate`` JSON object): the excitation (hammer force, or the load cell for a
    release), each sensor's displacement and acceleration against time, and the acceleration amplitude
    spectra with the model's frequencies marked."""
    t = np.asarray(out["time_s"])
    sensors = out["sensors"]
    hammer = out["excitation"]["kind"] == "hammer"
    fig, axes = plt.subplots(4, 1, figsize=(9, 10.5))
    cell = np.asarray(out["load_cell_n"], dtype=float)
    if hammer:
        axes[0].plot(t, out["force_n"], color="k", lw=0.8, label="hammer force")
    axes[0].plot(t, cell - cell[0], color="tab:green", lw=0.8, label="load-cell change")
    axes[0].set_ylabel("force [N]")
    fig.suptitle(("hammer" if hammer else "released weight") + f" test, {out['method']} response"
                 + (f"\n{title}" if title else ""), fontsize=9)
    freq = np.fft.rfftfreq(t.size, t[1] - t[0])
    for s in sensors:
        label = f"sensor at {s['position_m']:.3g} m ({s['from_right_m']:.3g} m from the right end)"
        if s.get("direction_name", "vertical") != "vertical":
            label += f", {s['direction_name']}"
        axes[1].plot(t, 1e3 * np.asarray(s["displacement_m"], dtype=float), lw=0.7, label=label)
        axes[2].plot(t, s["acceleration_m_s2"], lw=0.7, label=label)
        amplitude = 2.0 * np.abs(np.fft.rfft(np.asarray(s["acceleration_m_s2"], dtype=float))) / t.size
        axes[3].semilogy(freq, amplitude + 1e-300, lw=0.7, label=label)
    three_d = "model_out_of_plane_frequency_hz" in out
    for f in out.get("model_frequency_hz", []):
        axes[3].axvline(f, color="tab:red", lw=0.6, ls=":",
                        label="model frequencies, in-plane" if three_d else "model frequencies")
    for f in out.get("model_out_of_plane_frequency_hz", []):
        axes[3].axvline(f, color="tab:green", lw=0.6, ls="--", label="model frequencies, out-of-plane")
    axes[1].set_ylabel("displacement [mm]")
    axes[2].set_ylabel("acceleration [m/s²]")
    for ax in axes[:3]:
        ax.set_xlabel("time [s]")
    axes[3].set_xlim(0, min(60.0, freq[-1]))
    axes[3].set_xlabel("frequency [Hz]")
    axes[3].set_ylabel("acceleration amplitude [m/s²]")
    for ax in axes:
        ax.grid(alpha=0.3)
        _legend_outside(ax)
    fig.tight_layout()
    return figure_bytes(fig)


def stabilisation_png(diagram, identified, model_rows: list[dict], tones=(), title: str = "", families=()) -> bytes:
    """Stabilisation diagram like the paper's Fig. 9: poles per model order (stable in frequency and
    damping: filled, frequency only: open, new: dots) over the summed FRF magnitude, with the model
    frequencies and the identified ones marked, and the stable columns at combination tones of a nonlinear
    test (``tones``, see `identify.combination_columns`) labelled as such.  ``families``: further panels
    below, ``(heading, diagram, identified, model_rows, tones)`` each (a 3-D test's out-of-plane family)."""
    panels = [("in-plane family: " if families else "", diagram, identified, model_rows, tones), *families]
    fig, axes = plt.subplots(len(panels), 1, figsize=(10, 5.2 * len(panels)), squeeze=False)
    for ax, (heading, *panel) in zip(axes[:, 0], panels, strict=True):
        _stabilisation_panel(ax, *panel, (f"{title}\n" if title and ax is axes[0, 0] else "") + heading)
    fig.tight_layout()
    return figure_bytes(fig)


def _stabilisation_panel(ax, diagram, identified, model_rows, tones, heading: str) -> None:
    if diagram is None:
        ax.text(0.5, 0.5, "no channel reads this family", transform=ax.transAxes, ha="center", color="tab:red")
        ax.set_title(heading, fontsize=8)
        return
    styles = {0: dict(marker=".", color="0.6", ms=3, ls=""), 1: dict(marker="o", mfc="none", color="tab:orange",
              ms=4, ls=""), 2: dict(marker="o", color="tab:blue", ms=4, ls="")}
    labels = {0: "new pole", 1: "stable frequency", 2: "stable frequency and damping"}
    for code in (0, 1, 2):
        f = np.concatenate([fi[si == code] for fi, si in zip(diagram.frequency_hz, diagram.status, strict=True)])
        p = np.concatenate([np.full(np.count_nonzero(si == code), o)
                            for o, si in zip(diagram.orders, diagram.status, strict=True)])
        if f.size:
            ax.plot(f, p, label=labels[code], **styles[code])
    for row in model_rows:
        ax.axvline(row["frequency_hz"], color="tab:red", lw=0.8, ls=":", label="model (eigen-analysis)")
    top = float(np.max(diagram.orders))
    for tone in tones:
        ax.axvline(tone["frequency_hz"], color="tab:purple", lw=0.8, ls="--", label="combination tone (not a mode)")
        ax.text(tone["frequency_hz"], top, tone["combination"], rotation=90, fontsize=7, color="tab:purple",
                ha="right", va="top")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("model order")
    ax.set_xlim(*diagram.band_hz)
    frf = diagram.frf
    keep = (frf.frequency_hz >= diagram.band_hz[0]) & (frf.frequency_hz <= diagram.band_hz[1])
    twin = ax.twinx()
    twin.semilogy(frf.frequency_hz[keep], np.sum(np.abs(frf.h[keep]), axis=1), color="k", lw=0.8)
    twin.set_ylabel("sum of |H1| (accelerance) [m/s²/N]")
    ax.set_title(heading + "identified: " + ", ".join(f"{f:.3f} Hz" for f in identified.frequency_hz), fontsize=8)
    _legend_outside(ax, x=1.1)


def monte_carlo_png(parameters: dict, frequency_hz, ok, summary: dict, title: str = "") -> bytes:
    """A Monte Carlo study on four panels: a histogram of each mode's frequency over the ok samples (as
    percent deviations from the mode's mean); each mode's frequency against the parameter that drives
    mode 1 most (largest first-order Sobol index); per mode and parameter the Spearman rank correlation;
    and the first-order Sobol index with, when the study recorded gradients, the derivative-based upper
    bound on the total index (x)."""
    modes = frequency_hz.shape[1]
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.6))
    f = frequency_hz[ok]
    names = list(parameters)
    ax = axes[0, 0]
    for j in range(modes):  # as deviations from each mode's mean, so that the modes' spreads compare
        if f.shape[0]:
            mean = summary["modes"][j]["mean_hz"]
            ax.hist(100 * (f[:, j] / mean - 1), bins=40, histtype="step", lw=1.4, color=f"C{j}",
                    label=f"mode {j + 1} ({mean:.3g} Hz)")
    if not f.shape[0]:
        for panel in axes.flat:
            panel.text(0.5, 0.5, "no sample was resolved", transform=panel.transAxes, ha="center", color="tab:red")
    ax.set_xlabel("frequency - its mean [% of the mean]")
    ax.set_ylabel("samples")
    ax.set_title(f"{int(ok.sum())} of {ok.size} samples resolved", fontsize=9)
    if f.shape[0]:
        ax.legend(fontsize=7)
    ax = axes[0, 1]
    first = [summary["modes"][0]["sobol_first_order"][n] for n in names]
    lead = names[int(np.nanargmax([np.nan if v is None else v for v in first]))] if any(
        v is not None for v in first) else names[0]
    x = np.asarray(parameters[lead])[ok]
    shown = np.linspace(0, x.size - 1, min(x.size, 2000)).astype(int)  # at most 2000 points per mode
    for j in range(modes):
        if f.shape[0]:
            ax.scatter(x[shown], f[shown, j] / np.mean(f[:, j]), s=3, alpha=0.5, color=f"C{j}", label=f"mode {j + 1}")
    ax.set_xlabel(lead)
    ax.set_ylabel("frequency / its mean")
    ax.set_title(f"against the leading parameter of mode 1 ({lead})", fontsize=9)
    width = 0.8 / max(modes, 1)
    positions = np.arange(len(names))
    for panel, key, label in ((axes[1, 0], "spearman", "Spearman rank correlation"),
                              (axes[1, 1], "sobol_first_order", "first-order Sobol index")):
        for j in range(modes):
            values = [summary["modes"][j][key][n] for n in names]
            panel.bar(positions + j * width, [np.nan if v is None else v for v in values], width, color=f"C{j}",
                      label=f"mode {j + 1}")
            if key == "sobol_first_order" and "total_index_bound" in summary["modes"][j]:
                bound = [summary["modes"][j]["total_index_bound"][n] for n in names]
                panel.scatter(positions + j * width, [np.nan if v is None else min(v, 1.05) for v in bound],
                              marker="x", color="k", s=18, zorder=3,
                              label="total-index bound (DGSM)" if j == 0 else None)
        panel.set_xticks(positions + 0.4 - width / 2, names, rotation=20, ha="right", fontsize=8)
        panel.axhline(0.0, color="k", lw=0.6)
        panel.set_ylim(*((-1, 1) if key == "spearman" else (-0.05, 1.1)))
        panel.set_ylabel(label)
    _legend_outside(axes[0, 1])
    _legend_outside(axes[1, 1])
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return figure_bytes(fig)
