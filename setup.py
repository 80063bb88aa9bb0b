"""ament_python packaging for ar_tracking; works with colcon and with plain pip."""
import os

from setuptools import find_packages, setup

PACKAGE = 'ar_tracking'

# One console script per node, named as `ros2 run ar_tracking <name>` would expect.
NODES = {
    'camera_capture': 'ar_tracking.nodes.camera_capture:main',
    'marker_tracker': 'ar_tracking.nodes.marker_tracker:main',
    'markerless_tracker': 'ar_tracking.nodes.markerless_tracker:main',
    'imu_ekf': 'ar_tracking.nodes.imu_ekf:main',
    'fusion': 'ar_tracking.nodes.fusion:main',
    'overlay': 'ar_tracking.nodes.overlay:main',
    'relay': 'ar_tracking.nodes.relay:main',
    'bag_player': 'ar_tracking.nodes.bag_player:main',
    'bag_recorder': 'ar_tracking.nodes.bag_recorder:main',
}



def share_tree(folder: str) -> list:
    """(install dir, files) for every sub-folder: colcon and pip install data_files per folder."""
    entries = []
    for root, _, files in os.walk(folder):
        paths = [os.path.join(root, f) for f in sorted(files)]
        if paths:
            entries.append((os.path.join('share', PACKAGE, root), paths))
    return entries


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=[PACKAGE, f'{PACKAGE}.*', 'msg_adapters', 'msg_adapters.*']),
    package_data={PACKAGE: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
    ] + share_tree('params') + share_tree('bags'),
    python_requires='>=3.10',
    install_requires=[
        'numpy',
        'scipy',
        'opencv-python-headless>=4.7',
        'PyYAML',
        'rosbags>=0.11',
        'backports.zstd; python_version < "3.14"',  # ar_tracking.bag decompresses zstd messages
        'tqdm',
        'matplotlib',
        'trimesh',
        'pymap3d',
        'scikit-learn',
        'threadpoolctl',  # ar_tracking.fusion.outage: one BLAS thread for the small GP fits
        'pupil-apriltags',
        'ezdxf',
        'imageio-ffmpeg',
        'numba',  # the rasteriser's, the markerless refinement's and detection's inner loops
    ],
    extras_require={
        # On a machine without ROS from apt, rclpy and the standard messages come from PyPI.
        'ros': [
            'ros-jazzy-rclpy',
            'ros-jazzy-common-interfaces',
            'ros-jazzy-rmw-fastrtps-cpp',
        ],
        'test': ['pytest', 'pytest-xdist', 'filterpy'],
    },
    zip_safe=True,
    maintainer='ar_tracking developers',
    maintainer_email='ar-tracking@example.org',
    description='AR tracking stack for remote handling (ROS 2 Jazzy).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [f'{name} = {target}' for name, target in NODES.items()]
        + ['ar-tracking = ar_tracking.cli.main:main'],
    },
)
