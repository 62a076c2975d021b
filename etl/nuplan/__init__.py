"""etl/nuplan"""
