# An example hardware set-up: copy it, edit it, and run
#   scripts/run.sh --hardware config/my_lab.yaml
# The same graph runs as on the simulated arena, but the camera node reads
# the real IP camera and bt_bridge opens the robots' real serial ports.
# See docs/hardware.md (binding Bluetooth serial ports with rfcomm).

camera:
  # Any `source` the camera node takes: an HTTP snapshot URL (the paper's IP
  # camera answers GET with a BMP image), an RTSP/MJPEG URL, a device index
  # such as "0", or a folder of images.
  source: http://ipcam.local/snapshot.bmp

# The robots of this lab (path relative to this file): serial URLs such as
# /dev/rfcomm0 (Bluetooth, bound with rfcomm) or /dev/ttyUSB0 (cable).
robots_file: robots_lab.yaml
