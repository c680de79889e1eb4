"""The behaviour-tree executive. Imports skills; never imports cv2 or rtde_*."""
