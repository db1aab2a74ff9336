"""placeholder"""
def robustness(result, directory):
    return []
def generalisation(result, directory):
    return []
