from setuptools import setup, find_packages

setup(
    name='pickle_serializer',
    version='0.1',
    packages=find_packages(),
    install_requires=[],
)
