"""ROS 2 image messages -> HWC uint8 RGB arrays (the env's camera format)."""

from __future__ import annotations

import numpy as np

from lerobot_grasp.deploy.config import AdapterError


def decode_image(msg, size=None, topic: str = "") -> np.ndarray:
    """``CompressedImage`` (jpeg/png) or ``Image`` (rgb8/bgr8/rgba8/bgra8/mono8) -> HWC uint8 RGB."""
    import cv2

    data = bytes(msg.data) if not isinstance(msg.data, (bytes, bytearray)) else msg.data
    if hasattr(msg, "encoding"):  # raw Image
        enc = msg.encoding.lower()
        ch = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1}.get(enc)
        if ch is None:
            raise AdapterError(f"{topic}: image encoding {msg.encoding!r} not supported (rgb8, bgr8, rgba8, bgra8, mono8)")
        arr = np.frombuffer(data, np.uint8)
        if arr.size != msg.height * msg.step:
            raise AdapterError(f"{topic}: image data has {arr.size} bytes, expected height*step = {msg.height * msg.step}")
        img = arr.reshape(msg.height, msg.step)[:, : msg.width * ch].reshape(msg.height, msg.width, ch)
        if enc.startswith("bgr"):
            img = img[..., [2, 1, 0]]
        elif enc == "mono8":
            img = np.repeat(img, 3, axis=2)
        img = np.ascontiguousarray(img[..., :3])
    else:
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise AdapterError(f"{topic}: compressed image ({msg.format!r}) could not be decoded")
        img = img[..., ::-1].copy()
    if size is not None and img.shape[:2] != tuple(size):
        img = cv2.resize(img, (size[1], size[0]), interpolation=cv2.INTER_AREA)
    return img
