"""Known tones as WAV files, and how strong a tone is in a recording (ROS-free).

Not used by the node: the call's tests and benchmark feed a tone to one side's
microphone and look for it on the other side.
"""

from __future__ import annotations

import wave
from pathlib import Path

import numpy as np

SAMPLE_RATE_HZ = 48_000
AMPLITUDE = 0.5  # of full scale
BAND_HZ = 20.0  # half-width of the band a tone's energy is summed over
LOUD_RMS = 0.05  # of full scale: a recording's part this loud is sound, the rest silence
LOUD_WINDOW_S = 0.1  # the RMS is taken over windows this long


def write_tone(path: Path, freq_hz: float, seconds: float, rate_hz: int = SAMPLE_RATE_HZ) -> Path:
    """A mono 16-bit WAV of a sine at ``freq_hz``."""
    t_s = np.arange(int(seconds * rate_hz)) / rate_hz
    pcm = (AMPLITUDE * 32767 * np.sin(2 * np.pi * freq_hz * t_s)).astype("<i2")
    with wave.open(str(path), "wb") as out:
        out.setnchannels(1)
        out.setsampwidth(2)
        out.setframerate(rate_hz)
        out.writeframes(pcm.tobytes())
    return path


def read_wav(path: Path) -> tuple[np.ndarray, int]:
    """(samples as float in [-1, 1], first channel; sample rate Hz) of a 16-bit WAV."""
    with wave.open(str(path), "rb") as wav:
        channels, rate_hz = wav.getnchannels(), wav.getframerate()
        pcm = np.frombuffer(wav.readframes(wav.getnframes()), "<i2")
    return pcm.reshape(-1, channels)[:, 0].astype(np.float64) / 32768.0, rate_hz


def tone_share(samples: np.ndarray, rate_hz: int, freq_hz: float) -> float:
    """The share (0..1) of the signal's energy within BAND_HZ of ``freq_hz``; 0 if silent."""
    if samples.size == 0:
        return 0.0
    power = np.abs(np.fft.rfft(samples * np.hanning(samples.size))) ** 2
    freqs = np.fft.rfftfreq(samples.size, 1.0 / rate_hz)
    total = float(power.sum())
    if total <= 0.0:
        return 0.0
    return float(power[np.abs(freqs - freq_hz) <= BAND_HZ].sum()) / total


def loud_part(samples: np.ndarray, rate_hz: int) -> tuple[np.ndarray, int]:
    """(the samples whose LOUD_WINDOW_S window's RMS is above LOUD_RMS, the index of the
    first such window; the recording's length if none is): a recording's sound, and where
    it starts."""
    window = max(1, int(rate_hz * LOUD_WINDOW_S))
    if samples.size < window:
        return samples[:0], samples.size
    rms = np.sqrt(np.convolve(samples**2, np.ones(window) / window, "valid"))
    loud = rms > LOUD_RMS
    first = int(np.argmax(loud)) if loud.any() else samples.size
    return samples[: rms.size][loud], first
